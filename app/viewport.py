"""`Viewport`: the VTK view of the state's clip, updated in place as clip and frame change."""

from __future__ import annotations

import os

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QVBoxLayout, QWidget

from app.state import AppState, Clip
from viewers.skeleton_scene import PERSON_COLOURS, SkeletonScene

# pyvistaqt reaches Qt through qtpy: make sure it picks the binding this app uses.
os.environ.setdefault("QT_API", "pyside6")
from pyvistaqt import QtInteractor  # noqa: E402


class Viewport(QWidget):
    """Listens to ``state.clip_changed`` and ``state.frame_changed``.

    The `SkeletonScene` is built for the first clip; later clips go through
    `SkeletonScene.set_motion`, which keeps the actors when the layout is unchanged.
    ``drawn`` is emitted after a new clip has been rendered.
    """

    drawn = Signal()

    def __init__(self, state: AppState, parent: QWidget | None = None) -> None:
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
        state.clip_changed.connect(self.show_clip)
        state.frame_changed.connect(self.show_frame)
        if state.clip is not None:
            self.show_clip(state.clip)

    def show_clip(self, clip: Clip) -> None:
        k = clip.motion.num_persons // max(clip.persons_per_sample, 1)
        colours = PERSON_COLOURS[: clip.persons_per_sample] if k > 1 else PERSON_COLOURS
        frame = min(self.state.frame, clip.num_frames - 1)
        if self.scene is None:
            self.scene = SkeletonScene(
                self.plotter,
                clip.motion,
                camera=self.camera_preset,
                person_colours=colours,
                trails=self.trails,
                ghost=self.ghost,
            )
            self.scene.set_frame(frame)
            self.rebuilt += 1
        elif not self.scene.set_motion(clip.motion, frame=frame, person_colours=colours):
            self.rebuilt += 1
        self.drawn.emit()

    def show_frame(self, frame: int) -> None:
        if self.scene is not None and frame < self.scene.num_frames:
            self.scene.set_frame(frame, render=self.isVisible())

    def set_camera(self, preset: str) -> None:
        self.camera_preset = preset
        if self.scene is not None:
            self.scene.set_camera(preset)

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
