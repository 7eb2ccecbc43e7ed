"""`Viewport`: the VTK view of the state's clip, updated in place as clip and frame change.

The camera is fitted to every new clip (all persons and frames, `viewers.framing`) unless
the user moved it since the last fit; `Viewport.fit_view` and re-choosing a preset fit it
again. Anti-aliasing defaults to off on software OpenGL (`viewers.render_quality`).
"""

from __future__ import annotations

import os
import time

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QVBoxLayout, QWidget

from app.state import AppState, Clip
from viewers.render_quality import default_antialias, opengl_renderer, set_antialias
from viewers.skeleton_scene import PERSON_COLOURS, SkeletonScene

# pyvistaqt reaches Qt through qtpy: make sure it picks the binding this app uses.
os.environ.setdefault("QT_API", "pyside6")
from pyvistaqt import QtInteractor  # noqa: E402


def cell_labels(clip: Clip) -> tuple[str, ...]:
    """``"seed N"`` per grid cell of ``clip`` (none for a single sample)."""
    if len(clip.samples) < 2:
        return ()
    return tuple(f"seed {m.seed}" if m.seed is not None else "" for m in clip.samples)


class Viewport(QWidget):
    """Listens to ``state.clip_changed`` and ``state.frame_changed``.

    The `SkeletonScene` is built for the first clip; later clips go through
    `SkeletonScene.set_motion`, which keeps the actors when the layout is unchanged and
    renders once. ``drawn`` is emitted after a new clip has been rendered; ``draw_ms`` is
    how long that took (scene update and render). ``antialias`` None: decided by the
    OpenGL renderer once the view has a context (off for software rasterisers).
    """

    drawn = Signal()
    antialias_decided = Signal(bool)  # the default was chosen from the OpenGL renderer

    def __init__(
        self, state: AppState, parent: QWidget | None = None, *, antialias: bool | None = None
    ) -> None:
        super().__init__(parent)
        self.state = state
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.plotter = QtInteractor(self, auto_update=False)
        layout.addWidget(self.plotter)
        self.scene: SkeletonScene | None = None
        self.camera_preset = "front"
        self.trails = False  # View → Root trails
        self.ghost = False  # View → Ghost of past frames
        self.rebuilt = 0  # clips that needed new actors (the first one included)
        self.draw_ms: float | None = None  # the last clip's scene update + render
        self.frames_drawn = 0  # frames rendered by show_frame (playback benchmarks)
        self._antialias = antialias
        self.gl_renderer = ""
        # QVTKRenderWindowInteractor.resizeEvent sizes the render window, then configures.
        self.plotter.iren.add_observer("ConfigureEvent", self._on_resized)
        state.clip_changed.connect(self.show_clip)
        state.frame_changed.connect(self.show_frame)
        if state.clip is not None:
            self.show_clip(state.clip)

    # --- render quality -------------------------------------------------------------

    @property
    def antialias(self) -> bool:
        """Multisample anti-aliasing is on."""
        return self.plotter.render_window.GetMultiSamples() > 0

    def set_antialias(self, enabled: bool | None) -> None:
        """On, off, or None: the default for this OpenGL (off when it renders in software)."""
        self._antialias = enabled
        if enabled is None:
            self._apply_default_antialias()
        else:
            set_antialias(self.plotter.render_window, bool(enabled))
            self._render()

    def _apply_default_antialias(self) -> None:
        """Once the render window has a GL context, read its renderer string."""
        if not self.gl_renderer:
            self.gl_renderer = opengl_renderer(self.plotter.render_window)
        if self.gl_renderer and self._antialias is None:
            enabled = default_antialias(self.gl_renderer)
            set_antialias(self.plotter.render_window, enabled)
            self.antialias_decided.emit(enabled)

    # --- clips and frames -----------------------------------------------------------

    def show_clip(self, clip: Clip) -> None:
        start = time.perf_counter()
        k = clip.motion.num_persons // max(clip.persons_per_sample, 1)
        colours = PERSON_COLOURS[: clip.persons_per_sample] if k > 1 else PERSON_COLOURS
        frame = min(self.state.frame, clip.num_frames - 1)
        labels = cell_labels(clip)
        if self.scene is None:
            if self._antialias is not None:
                set_antialias(self.plotter.render_window, self._antialias)
            self.scene = SkeletonScene(
                self.plotter,
                clip.motion,
                camera=self.camera_preset,
                person_colours=colours,
                trails=self.trails,
                ghost=self.ghost,
                cell_labels=labels,
            )
            self.scene.set_frame(frame, render=False)
            self._render()
            self.rebuilt += 1
        elif not self.scene.set_motion(
            clip.motion, frame=frame, person_colours=colours, cell_labels=labels, render=False
        ):
            self.rebuilt += 1
            self._render()
        else:
            self._render()
        self.draw_ms = (time.perf_counter() - start) * 1000.0
        self.drawn.emit()

    def _render(self) -> None:
        self.plotter.render()
        if self._antialias is None and not self.gl_renderer:
            self._apply_default_antialias()

    def show_frame(self, frame: int) -> None:
        if self.scene is not None and frame < self.scene.num_frames:
            visible = self.isVisible()
            self.scene.set_frame(frame, render=visible)
            self.frames_drawn += visible
            if visible and self._antialias is None and not self.gl_renderer:
                self._apply_default_antialias()  # the first render had no GL context yet

    # --- camera ---------------------------------------------------------------------

    @property
    def camera_moved(self) -> bool:
        """The user moved the camera since it was last fitted."""
        return self.scene is not None and self.scene.camera_moved

    def set_camera(self, preset: str) -> None:
        """Aim with ``preset``, fitted to the clip; choosing the current preset again
        re-applies it (the way back after orbiting)."""
        self.camera_preset = preset
        if self.scene is not None:
            self.scene.set_camera(preset, render=self.isVisible())

    def fit_view(self) -> None:
        """View → Fit view (F): the current preset, fitted to every joint of the clip."""
        self.set_camera(self.camera_preset)

    def _on_resized(self, *_args) -> None:
        """The render window got a new size (its aspect ratio): fit again, unless the user
        has taken the camera over."""
        if self.scene is None:
            return
        self.scene.size_overlays()
        if not self.scene.camera_moved:
            self.scene.fit(render=False)

    # --- options --------------------------------------------------------------------

    def set_trails(self, enabled: bool) -> None:
        self.trails = bool(enabled)
        if self.scene is not None:
            self.scene.set_trails(self.trails, render=self.isVisible())

    def set_ghost(self, enabled: bool) -> None:
        self.ghost = bool(enabled)
        if self.scene is not None:
            self.scene.set_ghost(self.ghost, render=self.isVisible())

    def close_plotter(self) -> None:
        """Free the VTK render window while its GL context still exists."""
        self.plotter.close()
