"""`SideBySideScene`: several clips in one plotter, one subplot each, on one shared clock.

The plotter must have been made with ``shape=(1, n)`` for n clips: an off-screen
``pyvista.Plotter`` (video export) or the app's ``QtInteractor`` (the comparison view). Each
subplot holds a `SkeletonScene` and a title. With a fixed camera preset (front, side, top)
the subplots share one camera (turning one view turns the others); ``"follow"`` gives every
subplot its own camera, since each group moves on its own.

Clips of different lengths play on one clock: frame ``i`` shows frame ``min(i, T_k - 1)`` of
clip k, so a shorter clip holds its last pose until the longest one ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import pyvista as pv

from core.motion import Motion
from viewers.framing import fit_camera
from viewers.skeleton_scene import TEXT_COLOUR, CameraPreset, SkeletonScene, rendering_held

_TITLE_CORNER = "upper_left"  # a corner annotation: placed in the subplot at any size
_TITLE_INDEX = 2  # vtkCornerAnnotation's number for the upper-left corner


def centred(motion: Motion) -> Motion:
    """``motion`` moved on the ground plane so that its mean root position is at x = z = 0.

    Real clips start anywhere in the room, generated ones around the origin; centring both
    lets one shared camera frame them alike.
    """
    joints = motion.joints.copy()
    centre = joints[:, :, 0, :].reshape(-1, 3).mean(0)
    joints[..., 0] -= centre[0]
    joints[..., 2] -= centre[2]
    return Motion(
        joints, motion.skeleton, motion.fps, motion.action, motion.seed, dict(motion.metadata)
    )


class SideBySideScene:
    """One `SkeletonScene` per clip, in subplots ``(0, 0) .. (0, n - 1)`` of ``plotter``.

    Args:
        plotter: a pyvista plotter with ``shape=(1, n)``, n = ``len(motions)``.
        motions: the clips, left to right.
        titles: one line shown at the top of each subplot (default: none).
        camera: the camera preset of every subplot.
        person_colours: per clip, the colours of its persons (None: the default palette).
        bone_width / joint_size / scale: as for `SkeletonScene` (``scale`` also sizes the
            titles).
    """

    def __init__(
        self,
        plotter: pv.BasePlotter,
        motions: Sequence[Motion],
        *,
        titles: Sequence[str] | None = None,
        camera: CameraPreset = "front",
        person_colours: Sequence[Sequence[str] | None] | None = None,
        bone_width: float = 6.0,
        joint_size: float = 11.0,
        scale: float = 1.0,
    ) -> None:
        if not motions:
            raise ValueError("SideBySideScene: no clips to show")
        shape = tuple(plotter.shape)
        if shape != (1, len(motions)):
            raise ValueError(
                f"SideBySideScene: {len(motions)} clip(s) need a plotter of shape "
                f"(1, {len(motions)}), got {shape}"
            )
        titles = list(titles) if titles is not None else [""] * len(motions)
        colours = list(person_colours) if person_colours is not None else [None] * len(motions)
        if len(titles) != len(motions) or len(colours) != len(motions):
            raise ValueError("SideBySideScene: one title and colour set per clip, please")
        self.plotter = plotter
        self.frame = 0
        self.scenes: list[SkeletonScene] = []
        self.title_actors = []
        with rendering_held(plotter):
            for k, motion in enumerate(motions):
                plotter.subplot(0, k)
                self.scenes.append(
                    SkeletonScene(
                        plotter,
                        motion,
                        camera=camera,
                        bone_width=bone_width,
                        joint_size=joint_size,
                        person_colours=colours[k],
                        scale=scale,
                    )
                )
                self.title_actors.append(
                    plotter.add_text(
                        titles[k],
                        position=_TITLE_CORNER,
                        font_size=round(11 * scale),
                        color=TEXT_COLOUR,
                        render=False,
                    )  # fmt: skip
                )
            self.camera_preset: CameraPreset = camera
            self._linked = False
            self.set_camera(camera, render=False)
            self.set_frame(0, render=False)

    # --- clips ----------------------------------------------------------------------

    @property
    def motions(self) -> list[Motion]:
        return [scene.motion for scene in self.scenes]

    @property
    def num_frames(self) -> int:
        """The longest clip's length: the shared clock runs over this many frames."""
        return max(scene.num_frames for scene in self.scenes)

    @property
    def titles(self) -> list[str]:
        return [actor.get_text(_TITLE_INDEX) for actor in self.title_actors]

    def set_titles(self, titles: Sequence[str]) -> None:
        for actor, title in zip(self.title_actors, titles, strict=True):
            actor.set_text(_TITLE_INDEX, title)

    def set_motions(
        self,
        motions: Sequence[Motion],
        *,
        titles: Sequence[str] | None = None,
        person_colours: Sequence[Sequence[str] | None] | None = None,
        render: bool = True,
    ) -> None:
        """New clips in the same subplots (actors are reused where the layout allows); the
        camera is re-fitted to them unless the user moved it since the last fit, and the
        frame kept (clamped). Renders once at most."""
        if len(motions) != len(self.scenes):
            raise ValueError(f"SideBySideScene shows {len(self.scenes)} clips, got {len(motions)}")
        colours = list(person_colours) if person_colours is not None else [None] * len(motions)
        refit = not self.camera_moved
        with rendering_held(self.plotter):
            for k, (scene, motion) in enumerate(zip(self.scenes, motions, strict=True)):
                self.plotter.subplot(0, k)
                scene.set_motion(
                    motion, frame=0, person_colours=colours[k], reset_camera=False, render=False
                )
            if titles is not None:
                self.set_titles(titles)
            self.frame = min(self.frame, self.num_frames - 1)
            if refit:
                self.set_camera(self.camera_preset, render=False)
            self.set_frame(self.frame, render=False)
        if render:
            self.plotter.render()

    # --- the shared clock -----------------------------------------------------------

    def clip_frame(self, k: int, frame: int | None = None) -> int:
        """The frame clip k shows at shared frame ``frame`` (default: the current one)."""
        frame = self.frame if frame is None else frame
        return min(frame, self.scenes[k].num_frames - 1)

    def set_frame(self, i: int, *, render: bool = True) -> None:
        """Move every clip to shared frame ``i`` (0 <= i < `num_frames`)."""
        if not 0 <= i < self.num_frames:
            raise IndexError(f"frame {i} out of range 0..{self.num_frames - 1}")
        self.frame = i
        for k, scene in enumerate(self.scenes):
            self.plotter.subplot(0, k)
            scene.set_frame(self.clip_frame(k, i), render=False)
        if render:
            self.plotter.render()

    # --- camera ---------------------------------------------------------------------

    def set_camera(self, preset: CameraPreset, *, render: bool = True) -> None:
        """Aim every subplot with ``preset``; fixed presets share one camera, aimed so that
        the widest clip fits, ``"follow"`` keeps one camera per subplot."""
        link = preset != "follow" and len(self.scenes) > 1
        if link and not self._linked:
            self.plotter.link_views()
        elif not link and self._linked:
            self.plotter.unlink_views()
        self._linked = link
        for k, scene in enumerate(self.scenes):
            self.plotter.subplot(0, k)
            scene.set_camera(preset, render=False)
        if link:  # the shared camera fits every clip (`viewers.framing.fit_camera`)
            self.plotter.subplot(0, 0)
            fit_camera(self.plotter, [s.motion.joints for s in self.scenes], preset)
            for scene in self.scenes:
                scene.remember_camera()
        self.camera_preset = preset
        if render:
            self.plotter.render()

    @property
    def linked(self) -> bool:
        """The subplots share one camera."""
        return self._linked

    def fit(self, *, render: bool = True) -> None:
        """Fit view: re-apply the current preset to the clips."""
        self.set_camera(self.camera_preset, render=render)

    @property
    def camera_moved(self) -> bool:
        """A view's camera was moved by the user since the last fit."""
        return any(scene.camera_moved for scene in self.scenes)
