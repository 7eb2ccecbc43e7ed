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
from vtkmodules.vtkRenderingAnnotation import vtkLegendBoxActor
from vtkmodules.vtkRenderingCore import vtkPolyDataMapper

from core.motion import Motion
from viewers.framing import PRESET_VIEWS, fit_camera, group_centres, renderer_aspect
from viewers.legend import LEGEND_MAX_PERSONS, LEGEND_MIN_PERSONS, legend_entries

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
CAMERA_PRESETS: tuple[str, ...] = tuple(PRESET_VIEWS)
CAPTION_FONT_SIZE = 12
LABEL_FONT_SIZE = 13
LEGEND_ENTRY_HEIGHT = 0.03  # of the view's height
LEGEND_MIN_ENTRY_PIXELS = 18  # so that small videos still have a readable legend


@contextmanager
def rendering_held(plotter: pv.BasePlotter):
    """No render of ``plotter`` happens inside the block (adding or removing actors would
    otherwise render the whole scene each time); the caller renders once afterwards."""
    before = plotter.suppress_rendering
    plotter.suppress_rendering = True
    try:
        yield
    finally:
        plotter.suppress_rendering = before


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
        camera: initial camera preset, one of `CAMERA_PRESETS`; aimed by
            `viewers.framing.fit_camera` so that every joint of every frame is in view.
        bone_width / joint_size: line width and point size in pixels.
        person_colours: ``"#RRGGBB"`` colour of person p is ``person_colours[p % len]``
            (default `PERSON_COLOURS`); a grid of k samples of P persons passes P colours so
            that the same role has the same colour in every sample.
        legend: show the legend of persons (default: for 2–5 persons per sample).
        cell_labels: one label per grid cell (e.g. its seed), drawn above the cell's
            persons; the persons are split into ``len(cell_labels)`` equal groups.
        scale: multiplies line widths, point sizes and font sizes (1 for a 480-pixel-high
            view; exports pass their height / 480 so a 1080p video is not thin and tiny).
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
        legend: bool | None = None,
        cell_labels: Sequence[str] | None = None,
        scale: float = 1.0,
    ) -> None:
        if motion.num_frames == 0:
            raise ValueError("SkeletonScene: the motion has no frames")
        self.plotter = plotter
        self.motion = motion
        self.frame = 0
        self.camera_preset: CameraPreset = camera
        self.scale = float(scale)
        self._bone_width, self._joint_size = bone_width * self.scale, joint_size * self.scale
        self.person_colours: tuple[str, ...] = tuple(person_colours or PERSON_COLOURS)
        self.trails, self.ghost = bool(trails), bool(ghost)
        self._legend_wanted = legend
        self.cell_labels: tuple[str, ...] = tuple(cell_labels or ())
        self._renderer = plotter.renderer  # this scene's subplot (side-by-side plotters)
        self._camera_snapshot: np.ndarray | None = None
        self.legend_actor = None
        self.labels_actor = None
        self._legend_key: tuple | None = None

        with rendering_held(plotter):
            plotter.set_background(BACKGROUND)
            self.ground = pv.PolyData()
            self._ground_key: tuple | None = None
            self._set_ground(*self._bounds(motion))
            self.plotter.add_mesh(
                self.ground, style="wireframe", color=GRID_COLOUR, line_width=1,
                lighting=False, render=False,
            )  # fmt: skip
            self.persons = [self._add_person(p) for p in range(motion.num_persons)]
            self.caption = plotter.add_text(
                self._caption_text(),
                position=(round(10 * self.scale), round(10 * self.scale)),
                font_size=self._caption_font_size(),
                color=TEXT_COLOUR,
                render=False,
            )
            self._update_legend()
            self._update_cell_labels()
            self.set_camera(camera, render=False)

    # --- building (once per layout) -----------------------------------------------------

    def _caption_font_size(self) -> int:
        """`CAPTION_FONT_SIZE` × ``scale``, shrunk in views narrower than 4:3 (side-by-side
        subplots), down to 0.6 of it."""
        narrow = max(0.6, min(1.0, renderer_aspect(self._renderer) / (4 / 3)))
        return round(CAPTION_FONT_SIZE * self.scale * narrow)

    def size_overlays(self) -> None:
        """Size the caption and the legend for the view as it is now (after a resize)."""
        # ``add_text``'s font_size is half the text property's (pyvista doubles it).
        self.caption.GetTextProperty().SetFontSize(2 * self._caption_font_size())
        self._place_legend()

    @staticmethod
    def _bounds(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the clip ``(lo, hi)``, each ``(3,)``, over all persons and frames."""
        points = motion.joints.reshape(-1, 3)
        return points.min(0), points.max(0)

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
        bones_actor = self._rgb_actor(bones, cells=True)
        bones_actor.prop.line_width = self._bone_width
        bones_actor.prop.render_lines_as_tubes = True
        joints = pv.PolyData(points.copy())
        joints.point_data["rgb"] = joint_rgb
        joints_actor = self._rgb_actor(joints, cells=False)
        joints_actor.prop.point_size = self._joint_size
        joints_actor.prop.render_points_as_spheres = True
        person = _PersonActors(bones, joints, bones_actor, joints_actor)
        if self.trails:
            self._add_trail(p, person)
        if self.ghost:
            self._add_ghosts(p, person)
        return person

    def _rgb_actor(self, mesh: pv.PolyData, *, cells: bool) -> pv.Actor:
        """An actor coloured directly by ``mesh``'s uint8 ``"rgb"`` array (cell or point
        data), added to this scene's renderer without a render. Built from a mapper and an
        actor rather than through ``add_mesh``, whose option handling costs several
        milliseconds an actor (a grid of 8 two-person samples has 32 of them)."""
        mapper = vtkPolyDataMapper()
        mapper.SetInputData(mesh)
        if cells:
            mapper.SetScalarModeToUseCellFieldData()
        else:
            mapper.SetScalarModeToUsePointFieldData()
        mapper.SelectColorArray("rgb")
        mapper.SetColorModeToDirectScalars()
        mapper.ScalarVisibilityOn()
        actor = pv.Actor(mapper=mapper)
        self._renderer.add_actor(actor, reset_camera=False, pickable=False, render=False)
        return actor

    def _centre_rgb(self, p: int) -> np.ndarray:
        return self._person_rgb(p)[0].astype(np.float64) / 255.0

    def _add_trail(self, p: int, person: _PersonActors) -> None:
        """The root trail's mesh and actor (built once, the first time trails are shown)."""
        person.trail = pv.PolyData()
        self._set_trail_points(person.trail, self.motion.joints[p, : self.frame + 1, 0])
        with self._own_subplot():
            person.trail_actor = self.plotter.add_mesh(
                person.trail, color=self._centre_rgb(p), line_width=TRAIL_WIDTH * self.scale,
                lighting=False, render=False,
            )  # fmt: skip

    def _add_ghosts(self, p: int, person: _PersonActors) -> None:
        """One faded bone mesh per `GHOST_STEPS` entry (built once, when first shown)."""
        lines = np.array([(2, c, q) for c, q in self.motion.skeleton.bones])
        person.ghosts, person.ghost_actors = [], []
        for opacity in GHOST_OPACITIES:
            mesh = pv.PolyData(self.motion.joints[p, self.frame].copy(), lines=lines)
            with self._own_subplot():
                actor = self.plotter.add_mesh(
                    mesh, color=self._centre_rgb(p), opacity=opacity,
                    line_width=0.6 * self._bone_width, lighting=False, render=False,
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

    # --- legend and cell labels -----------------------------------------------------

    @property
    def persons_per_sample(self) -> int:
        """Persons of one sample: the grid's cell size, else every person of the clip."""
        cells = len(self.cell_labels) or int(self.motion.metadata.get("grid", 1) or 1)
        if cells > 1 and self.motion.num_persons % cells == 0:
            return self.motion.num_persons // cells
        return self.motion.num_persons

    @property
    def legend_entries(self) -> list[tuple[str, str]]:
        """What the legend shows: ``(text, colour)`` per person of one sample."""
        persons = self.persons_per_sample
        if self._legend_wanted is False:
            return []
        if self._legend_wanted is None and not (
            LEGEND_MIN_PERSONS <= persons <= LEGEND_MAX_PERSONS
        ):
            return []
        return legend_entries(self.motion, persons, self.person_colours)

    def _update_legend(self) -> None:
        """Build, replace or drop the legend box (upper right) to match the clip; its text is
        fitted to the box, a fixed fraction of the view, so it scales with the picture."""
        entries = self.legend_entries
        key = tuple(entries)
        if key == self._legend_key:
            return
        self._legend_key = key
        if self.legend_actor is not None:
            self._renderer.remove_actor(self.legend_actor, reset_camera=False, render=False)
            self.legend_actor = None
        if not entries:
            return
        legend = vtkLegendBoxActor()
        legend.SetNumberOfEntries(len(entries))
        marker = pv.Circle(radius=0.5, resolution=24)
        for i, (text, colour) in enumerate(entries):
            legend.SetEntry(i, marker, text, list(_rgb(colour)))
        legend.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
        legend.GetPosition2Coordinate().SetCoordinateSystemToNormalizedViewport()
        legend.SetUseBackground(True)
        legend.SetBackgroundColor(1.0, 1.0, 1.0)
        legend.SetBackgroundOpacity(0.85)
        legend.SetBorder(False)
        legend.GetEntryTextProperty().SetColor(*_rgb(TEXT_COLOUR))
        legend.SetPickable(False)
        self.legend_actor = legend
        self._place_legend()
        self._renderer.add_actor(legend, reset_camera=False, pickable=False, render=False)

    def _place_legend(self) -> None:
        """Size the legend box from the view's height (an entry is `LEGEND_ENTRY_HEIGHT` of
        it, at least `LEGEND_MIN_ENTRY_PIXELS`), so its text reads alike in a wide window, a
        narrow subplot or a 1080p video; upper right corner."""
        if self.legend_actor is None:
            return
        entries = self._legend_key or ()
        chars = max(len(text) for text, _ in entries)
        view_height = self._renderer.GetSize()[1]
        entry = max(
            LEGEND_ENTRY_HEIGHT, LEGEND_MIN_ENTRY_PIXELS / view_height if view_height else 0
        )
        height = min(0.4, entry * len(entries))
        aspect = renderer_aspect(self._renderer)
        width = min(0.45, entry * (0.45 * chars + 2.0) / aspect)
        self.legend_actor.SetPosition(1.0 - width - 0.01, 1.0 - height - 0.01)
        self.legend_actor.SetPosition2(width, height)

    def _cell_label_points(self) -> np.ndarray:
        """Where each cell label goes: above the tallest joint of its persons, ``(k, 3)``."""
        k = len(self.cell_labels)
        joints = self.motion.joints.reshape(k, -1, *self.motion.joints.shape[1:])
        points = joints.reshape(k, -1, 3)
        lo, hi = points.min(1), points.max(1)
        centre = (lo + hi) / 2
        return np.c_[centre[:, 0], hi[:, 1] + 0.25, centre[:, 2]]

    def _update_cell_labels(self) -> None:
        """One 2D label per grid cell, all in one actor; rebuilt when the labels change."""
        if self.labels_actor is not None:
            self._renderer.remove_actor(self.labels_actor, reset_camera=False, render=False)
            self.labels_actor = None
        k = len(self.cell_labels)
        if k < 2 or self.motion.num_persons % k:
            return
        with self._own_subplot():
            self.labels_actor = self.plotter.add_point_labels(
                self._cell_label_points(),
                list(self.cell_labels),
                font_size=round(LABEL_FONT_SIZE * self.scale),
                text_color=TEXT_COLOUR,
                bold=False,
                shape=None,
                show_points=False,
                always_visible=True,
                justification_horizontal="center",
                reset_camera=False,
                render=False,
            )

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
        cell_labels: Sequence[str] | None = None,
        reset_camera: bool | None = None,
        render: bool = True,
    ) -> bool:
        """Show ``motion`` instead of the current clip; returns whether actors were reused.

        With the same persons and bones the existing meshes are updated in place (points,
        colours, ground, caption); otherwise the person actors are replaced. ``frame``
        defaults to the current frame, clamped to the new clip. ``reset_camera`` (default:
        unless the camera was moved by the user since the last fit, `camera_moved`)
        re-fits the camera preset to the new clip. Renders once at most.
        """
        if motion.num_frames == 0:
            raise ValueError("SkeletonScene: the motion has no frames")
        refit = (not self.camera_moved) if reset_camera is None else reset_camera
        reuse = self.can_reuse(motion)
        colours = tuple(person_colours) if person_colours else self.person_colours
        recolour = colours != self.person_colours or motion.skeleton != self.motion.skeleton
        self.motion, self.person_colours = motion, colours
        self.cell_labels = tuple(cell_labels or ())
        self.frame = min(self.frame if frame is None else frame, motion.num_frames - 1)
        with rendering_held(self.plotter):
            self._set_ground(*self._bounds(motion))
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
                        self._renderer.remove_actor(actor, reset_camera=False, render=False)
                self.persons = [self._add_person(p) for p in range(motion.num_persons)]
            self._update_legend()
            self._update_cell_labels()
            if refit:
                self.set_camera(self.camera_preset, render=False)
            self.set_frame(self.frame, render=False)
        if render:
            self.plotter.render()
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
            camera = self._renderer.camera
            offset = np.asarray(camera.position, dtype=np.float64) - self._focal()
            self._aim(self._group_centre(), offset, tuple(camera.up))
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
        with rendering_held(self.plotter):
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
        with rendering_held(self.plotter):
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
        return group_centres(self.motion.joints[:, self.frame : self.frame + 1])[0]

    def _focal(self) -> np.ndarray:
        return np.asarray(self._renderer.camera.focal_point, dtype=np.float64)

    def _aim(self, focal: np.ndarray, offset: np.ndarray, up=(0.0, 1.0, 0.0)) -> None:
        camera = self._renderer.camera
        camera.focal_point = tuple(focal)
        camera.position = tuple(focal + offset)
        camera.up = up
        self._renderer.ResetCameraClippingRange()

    def _camera_state(self) -> np.ndarray:
        """What the user changes by orbiting, panning or zooming: the camera's offset from
        its focal point, its up, its view angle and (fixed presets) the focal point."""
        camera = self._renderer.camera
        position = np.asarray(camera.position, dtype=np.float64)
        focal = self._focal()
        anchor = np.zeros(3) if self.camera_preset == "follow" else focal
        return np.r_[position - focal, np.asarray(camera.up), camera.GetViewAngle(), anchor]

    def remember_camera(self) -> None:
        """Take the camera as it is now as the scene's own (not a user's move)."""
        self._camera_snapshot = self._camera_state()

    @property
    def camera_moved(self) -> bool:
        """The camera was moved (orbit, pan, zoom) since the scene last aimed it."""
        if self._camera_snapshot is None:
            return False
        return not np.allclose(self._camera_state(), self._camera_snapshot, rtol=1e-6, atol=1e-6)

    def fit_points(self) -> list[np.ndarray]:
        """The joints the camera must keep in view: every person and frame, ``(P, T, J, 3)``."""
        return [self.motion.joints]

    def set_camera(self, preset: CameraPreset, *, render: bool = True) -> None:
        """Aim with ``preset`` (front +Z, side +X, top +Y, or ``"follow"``: a raised
        front-right view that tracks the group every frame) so that every joint of every
        frame is in view (`viewers.framing.fit_camera`)."""
        if preset not in PRESET_VIEWS:
            raise ValueError(f"unknown camera preset {preset!r}; presets are {CAMERA_PRESETS}")
        self.camera_preset = preset
        fit = fit_camera(self.plotter, self.fit_points(), preset, renderer=self._renderer)
        self.size_overlays()  # the view's aspect may have changed too
        if preset == "follow":  # the fit is relative to the group centre, at every frame
            self._aim(self._group_centre(), fit.offset, tuple(fit.up))
        self.remember_camera()
        if render:
            self.plotter.render()

    def fit(self, *, render: bool = True) -> None:
        """Fit view: re-apply the current preset to the current clip."""
        self.set_camera(self.camera_preset, render=render)
