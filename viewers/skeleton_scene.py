"""`SkeletonScene`: stick-figure rendering of a `Motion` in any pyvista plotter.

Actors are built once; `SkeletonScene.set_frame` only moves points, so playback costs one
small array copy per person and frame. `SkeletonScene.set_motion` swaps in a new clip and
reuses the actors when the person and bone layout is unchanged (live resampling). The same
code renders into an off-screen ``pyvista.Plotter`` (tests, video export) and into the app's
``pyvistaqt.QtInteractor``.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pyvista as pv

from core.motion import Motion

# Okabe & Ito's colour-blind-safe palette, most distinct first. Yellow and sky blue
# come last: they read poorly on the white background.
PERSON_COLOURS: tuple[str, ...] = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # bluish green
    "#CC79A7",  # reddish purple
    "#E69F00",  # orange
    "#56B4E9",  # sky blue
    "#F0E442",  # yellow
)
BACKGROUND = "white"
GRID_COLOUR = "#B0B0B0"
TEXT_COLOUR = "#202020"

GHOST_STEPS: tuple[int, ...] = (3, 6, 9)  # frames back of each ghost pose, nearest first
GHOST_OPACITIES: tuple[float, ...] = (0.35, 0.22, 0.12)
TRAIL_WIDTH = 3.0

CameraPreset = Literal["front", "side", "top", "follow"]
CAMERA_PRESETS: tuple[str, ...] = ("front", "side", "top", "follow")


def _rgb(hex_colour: str) -> np.ndarray:
    """``"#RRGGBB"`` -> float RGB in [0, 1], shape ``(3,)``."""
    h = hex_colour.lstrip("#")
    return np.array([int(h[k : k + 2], 16) for k in (0, 2, 4)], dtype=np.float64) / 255.0


def side_colours(base: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, left, right) uint8 RGB shades of one person's colour.

    The left side is the colour blended 45% towards white, the right side darkened to 60%,
    so the sides stay apart even in greyscale.
    """
    c = _rgb(base)
    left = c + 0.45 * (1.0 - c)
    right = 0.6 * c
    return tuple((np.clip(x, 0, 1) * 255).round().astype(np.uint8) for x in (c, left, right))


@dataclass
class _PersonActors:
    bones: pv.PolyData  # J points, one line cell per bone
    joints: pv.PolyData  # J points, one vertex cell per joint
    bones_actor: object = None
    joints_actor: object = None
    trail: pv.PolyData | None = None  # the root's path up to the current frame
    trail_actor: object = None
    ghosts: list[pv.PolyData] | None = None  # one bone mesh per `GHOST_STEPS` entry
    ghost_actors: list[object] | None = None

    @property
    def actors(self) -> list[object]:
        extras = [self.trail_actor, *(self.ghost_actors or [])]
        return [self.bones_actor, self.joints_actor, *(a for a in extras if a is not None)]


class SkeletonScene:
    """Stick figures of every person in a `Motion`, plus a ground grid and a caption.

    Args:
        plotter: any pyvista ``BasePlotter`` (off-screen ``Plotter`` or ``QtInteractor``).
        motion: the clip; ``motion.joints`` is ``(P, T, J, 3)`` metres, Y up.
        camera: initial camera preset, one of `CAMERA_PRESETS`.
        bone_width / joint_size: line width and point size in pixels.
        person_colours: ``"#RRGGBB"`` colour of person p is ``person_colours[p % len]``
            (default `PERSON_COLOURS`); a grid of k samples of P persons passes P colours so
            that the same role has the same colour in every sample.
    """

    def __init__(
        self,
        plotter: pv.BasePlotter,
        motion: Motion,
        *,
        camera: CameraPreset = "front",
        bone_width: float = 6.0,
        joint_size: float = 11.0,
        person_colours: Sequence[str] | None = None,
        trails: bool = False,
        ghost: bool = False,
    ) -> None:
        if motion.num_frames == 0:
            raise ValueError("SkeletonScene: the motion has no frames")
        self.plotter = plotter
        self.motion = motion
        self.frame = 0
        self.camera_preset: CameraPreset = camera
        self._bone_width, self._joint_size = bone_width, joint_size
        self.person_colours: tuple[str, ...] = tuple(person_colours or PERSON_COLOURS)
        self.trails, self.ghost = bool(trails), bool(ghost)
        self._renderer = plotter.renderer  # this scene's subplot (side-by-side plotters)
        lo, hi = self._measure(motion)

        plotter.set_background(BACKGROUND)
        self.ground = pv.PolyData()
        self._ground_key: tuple | None = None
        self._set_ground(lo, hi)
        self.plotter.add_mesh(
            self.ground, style="wireframe", color=GRID_COLOUR, line_width=1, lighting=False
        )
        self.persons = [self._add_person(p) for p in range(motion.num_persons)]
        self.caption = plotter.add_text(
            self._caption_text(), position=(10, 10), font_size=12, color=TEXT_COLOUR
        )
        self.set_camera(camera)

    # --- building (once per layout) -----------------------------------------------------

    def _measure(self, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the clip ``(lo, hi)``, each ``(3,)``; sets the camera distances."""
        joints = motion.joints  # (P, T, J, 3)
        lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
        # Camera distance: fits the whole clip (never closer than for a 2 m box).
        self._extent = float(max(np.linalg.norm(hi - lo), 2.0))
        # The follow camera only needs to fit the group at one frame.
        spans = joints.max(axis=(0, 2)) - joints.min(axis=(0, 2))  # (T, 3)
        self._frame_extent = float(max(np.linalg.norm(spans, axis=-1).max(), 2.0))
        return lo, hi

    def _set_ground(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """A wireframe grid at y=0 with 0.5 m cells covering the clip's XZ footprint.

        The grid is snapped to whole cells, so small changes of the clip leave it untouched;
        otherwise the existing mesh is overwritten in place (its actor stays).
        """
        size = float(np.ceil(max(hi[0] - lo[0], hi[2] - lo[2], 3.0) + 2.0))
        centre_xz = np.round((lo[[0, 2]] + hi[[0, 2]]) / 2 / 0.5) * 0.5
        key = (size, float(centre_xz[0]), float(centre_xz[1]))
        if key == self._ground_key:
            return
        self._ground_key = key
        cells = int(size / 0.5)
        plane = pv.Plane(
            center=(centre_xz[0], 0.0, centre_xz[1]),
            direction=(0.0, 1.0, 0.0),
            i_size=size,
            j_size=size,
            i_resolution=cells,
            j_resolution=cells,
        )
        self.ground.copy_from(plane)

    def _person_rgb(self, p: int) -> np.ndarray:
        """``(J, 3)`` uint8 colour of each joint of person ``p`` (sides shaded apart)."""
        skeleton = self.motion.skeleton
        centre, left, right = side_colours(self.person_colours[p % len(self.person_colours)])
        joint_rgb = np.tile(centre, (skeleton.num_joints, 1))
        joint_rgb[list(skeleton.left_joints)] = left
        joint_rgb[list(skeleton.right_joints)] = right
        return joint_rgb

    def _add_person(self, p: int) -> _PersonActors:
        skeleton = self.motion.skeleton
        joint_rgb = self._person_rgb(p)
        points = self.motion.joints[p, self.frame].copy()  # (J, 3)

        bones = pv.PolyData(points, lines=np.array([(2, c, q) for c, q in skeleton.bones]))
        # A bone takes the side of its child joint (the shoulder bone is left, the neck centre).
        bones.cell_data["rgb"] = joint_rgb[[c for c, _ in skeleton.bones]]
        bones_actor = self.plotter.add_mesh(
            bones, scalars="rgb", rgb=True, line_width=self._bone_width, render_lines_as_tubes=True
        )

        joints = pv.PolyData(points.copy())
        joints.point_data["rgb"] = joint_rgb
        joints_actor = self.plotter.add_mesh(
            joints,
            scalars="rgb",
            rgb=True,
            point_size=self._joint_size,
            render_points_as_spheres=True,
        )
        person = _PersonActors(bones, joints, bones_actor, joints_actor)
        if self.trails:
            self._add_trail(p, person)
        if self.ghost:
            self._add_ghosts(p, person)
        return person

    def _centre_rgb(self, p: int) -> np.ndarray:
        return self._person_rgb(p)[0].astype(np.float64) / 255.0

    def _add_trail(self, p: int, person: _PersonActors) -> None:
        """The root trail's mesh and actor (built once, the first time trails are shown)."""
        person.trail = pv.PolyData()
        self._set_trail_points(person.trail, self.motion.joints[p, : self.frame + 1, 0])
        with self._own_subplot():
            person.trail_actor = self.plotter.add_mesh(
                person.trail, color=self._centre_rgb(p), line_width=TRAIL_WIDTH, lighting=False
            )

    def _add_ghosts(self, p: int, person: _PersonActors) -> None:
        """One faded bone mesh per `GHOST_STEPS` entry (built once, when first shown)."""
        lines = np.array([(2, c, q) for c, q in self.motion.skeleton.bones])
        person.ghosts, person.ghost_actors = [], []
        for opacity in GHOST_OPACITIES:
            mesh = pv.PolyData(self.motion.joints[p, self.frame].copy(), lines=lines)
            with self._own_subplot():
                actor = self.plotter.add_mesh(
                    mesh, color=self._centre_rgb(p), opacity=opacity,
                    line_width=0.6 * self._bone_width, lighting=False,
                )  # fmt: skip
            person.ghosts.append(mesh)
            person.ghost_actors.append(actor)

    @contextmanager
    def _own_subplot(self):
        """Make this scene's renderer the plotter's active one for a while (actors built
        lazily must land in the scene's own subplot, whichever subplot is active)."""
        renderers = self.plotter.renderers
        before = renderers.active_index
        mine = list(renderers).index(self._renderer)
        renderers.set_active_renderer(*renderers.index_to_loc(mine))
        try:
            yield
        finally:
            renderers.set_active_renderer(*renderers.index_to_loc(before))

    @staticmethod
    def _set_trail_points(trail: pv.PolyData, root: np.ndarray) -> None:
        """Overwrite ``trail`` in place with the polyline through ``root`` ``(n, 3)``."""
        root = np.asarray(root, dtype=np.float32)
        n = len(root)
        trail.points = root
        # One polyline cell over all points (a single point draws nothing).
        trail.lines = np.concatenate(([n], np.arange(n))) if n >= 2 else np.empty(0, int)

    def _recolour_extras(self, p: int, person: _PersonActors) -> None:
        centre = self._centre_rgb(p)
        for actor in (person.trail_actor, *(person.ghost_actors or [])):
            if actor is not None:
                actor.prop.color = centre

    def _caption_text(self) -> str:
        action = self.motion.action or "unlabelled"
        return f"{action}    frame {self.frame + 1}/{self.motion.num_frames}"

    # --- a new clip ---------------------------------------------------------------------

    def can_reuse(self, motion: Motion) -> bool:
        """Whether ``motion`` fits the current actors (same persons, joints and bones)."""
        return (
            motion.num_persons == self.motion.num_persons
            and motion.skeleton.num_joints == self.motion.skeleton.num_joints
            and motion.skeleton.bones == self.motion.skeleton.bones
        )

    def set_motion(
        self,
        motion: Motion,
        *,
        frame: int | None = None,
        person_colours: Sequence[str] | None = None,
        reset_camera: bool | None = None,
        render: bool = True,
    ) -> bool:
        """Show ``motion`` instead of the current clip; returns whether actors were reused.

        With the same persons and bones the existing meshes are updated in place (points,
        colours, ground, caption); otherwise the person actors are replaced. ``frame``
        defaults to the current frame, clamped to the new clip. ``reset_camera`` (default:
        only when the actors were replaced) re-aims the camera preset at the new clip.
        """
        if motion.num_frames == 0:
            raise ValueError("SkeletonScene: the motion has no frames")
        reuse = self.can_reuse(motion)
        colours = tuple(person_colours) if person_colours else self.person_colours
        recolour = colours != self.person_colours or motion.skeleton != self.motion.skeleton
        self.motion, self.person_colours = motion, colours
        self.frame = min(self.frame if frame is None else frame, motion.num_frames - 1)
        self._set_ground(*self._measure(motion))
        if reuse:
            if recolour:
                for p, person in enumerate(self.persons):
                    rgb = self._person_rgb(p)
                    person.bones.cell_data["rgb"] = rgb[[c for c, _ in motion.skeleton.bones]]
                    person.joints.point_data["rgb"] = rgb
                    self._recolour_extras(p, person)
        else:
            for person in self.persons:
                for actor in person.actors:
                    self.plotter.remove_actor(actor, render=False)
            self.persons = [self._add_person(p) for p in range(motion.num_persons)]
        if reset_camera if reset_camera is not None else not reuse:
            self.set_camera(self.camera_preset, render=False)
        self.set_frame(self.frame, render=render)
        return reuse

    # --- per frame ----------------------------------------------------------------------

    @property
    def num_frames(self) -> int:
        return self.motion.num_frames

    def set_frame(self, i: int, *, render: bool = True) -> None:
        """Move every person to frame ``i`` (0 <= i < T); no actor is created or removed."""
        if not 0 <= i < self.num_frames:
            raise IndexError(f"frame {i} out of range 0..{self.num_frames - 1}")
        self.frame = i
        for p, person in enumerate(self.persons):
            points = self.motion.joints[p, i].copy()  # (J, 3)
            person.bones.points = points
            person.joints.points = points
            self._update_extras(p, person)
        self.caption.input = self._caption_text()
        if self.camera_preset == "follow":
            self._aim(self._group_centre(), self.plotter.camera.position - self._focal())
        if render:
            self.plotter.render()

    def _update_extras(self, p: int, person: _PersonActors) -> None:
        """Move the trail and ghosts of person ``p`` to the current frame (when shown)."""
        i = self.frame
        if self.trails and person.trail is not None:
            self._set_trail_points(person.trail, self.motion.joints[p, : i + 1, 0])
        if self.ghost and person.ghosts is not None:
            for k, mesh, actor in zip(GHOST_STEPS, person.ghosts, person.ghost_actors, strict=True):
                # Before frame k there is no earlier pose to show: that ghost hides.
                actor.SetVisibility(i - k >= 0)
                mesh.points = self.motion.joints[p, max(i - k, 0)].copy()

    # --- options ------------------------------------------------------------------------

    def set_trails(self, enabled: bool, *, render: bool = True) -> None:
        """Show or hide every person's root trail (no actor is added or removed)."""
        self.trails = bool(enabled)
        for p, person in enumerate(self.persons):
            if person.trail_actor is None:
                if not self.trails:
                    continue
                self._add_trail(p, person)
            person.trail_actor.SetVisibility(self.trails)
            self._update_extras(p, person)
        if render:
            self.plotter.render()

    def set_ghost(self, enabled: bool, *, render: bool = True) -> None:
        """Show or hide the fading poses of earlier frames (no actor is added or removed)."""
        self.ghost = bool(enabled)
        for p, person in enumerate(self.persons):
            if person.ghost_actors is None:
                if not self.ghost:
                    continue
                self._add_ghosts(p, person)
            for actor in person.ghost_actors:
                actor.SetVisibility(self.ghost)
            self._update_extras(p, person)
        if render:
            self.plotter.render()

    # --- camera -------------------------------------------------------------------------

    def _group_centre(self) -> np.ndarray:
        """Mean joint position of all persons at the current frame, shape ``(3,)``."""
        return self.motion.joints[:, self.frame].reshape(-1, 3).mean(0).astype(np.float64)

    def _focal(self) -> np.ndarray:
        return np.asarray(self.plotter.camera.focal_point, dtype=np.float64)

    def _aim(self, focal: np.ndarray, offset: np.ndarray, up=(0.0, 1.0, 0.0)) -> None:
        camera = self.plotter.camera
        camera.focal_point = tuple(focal)
        camera.position = tuple(focal + offset)
        camera.up = up
        self.plotter.reset_camera_clipping_range()

    def set_camera(self, preset: CameraPreset, *, render: bool = True) -> None:
        """Aim at the group's centre from the front (+Z), side (+X), top (+Y) or, with
        ``"follow"``, from a raised front-right view that tracks the group every frame."""
        d = 1.6 * (self._frame_extent if preset == "follow" else self._extent)
        views = {
            "front": ((0.0, 0.0, d), (0.0, 1.0, 0.0)),
            "side": ((d, 0.0, 0.0), (0.0, 1.0, 0.0)),
            "top": ((0.0, d, 0.0), (0.0, 0.0, -1.0)),
            "follow": ((0.5 * d, 0.35 * d, 0.85 * d), (0.0, 1.0, 0.0)),
        }
        if preset not in views:
            raise ValueError(f"unknown camera preset {preset!r}; presets are {CAMERA_PRESETS}")
        self.camera_preset = preset
        offset, up = views[preset]
        self._aim(self._group_centre(), np.array(offset), up)
        if render:
            self.plotter.render()
