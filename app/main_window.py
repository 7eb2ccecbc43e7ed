"""The main window: a VTK viewport that loops a `Motion`, with play/pause and a frame slider."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QApplication,
    QComboBox,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QPushButton,
    QSlider,
    QVBoxLayout,
    QWidget,
)

# pyvistaqt reaches Qt through qtpy: make sure it picks the binding this app uses.
os.environ.setdefault("QT_API", "pyside6")
from pyvistaqt import QtInteractor  # noqa: E402

from core.motion import Motion  # noqa: E402
from viewers.skeleton_scene import CAMERA_PRESETS, SkeletonScene  # noqa: E402

# How long to wait for the viewport's first frame before taking a screenshot anyway.
_SCREENSHOT_FALLBACK_MS = 5000


class MainWindow(QMainWindow):
    """Plays the motion returned by ``motion_provider()`` in a loop at the motion's fps.

    Playback runs from a `QTimer` in the Qt event loop, so the window stays responsive.
    """

    def __init__(self, motion_provider: Callable[[], Motion], parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("ActFormer Lab")
        self.resize(1024, 768)
        self.motion_provider = motion_provider

        central = QWidget(self)
        layout = QVBoxLayout(central)
        self.viewport = QtInteractor(central, auto_update=False)
        layout.addWidget(self.viewport, stretch=1)

        controls = QHBoxLayout()
        self.play_button = QPushButton("Pause", central)
        self.play_button.setCheckable(True)
        self.play_button.setChecked(True)
        self.play_button.toggled.connect(self.set_playing)
        self.slider = QSlider(Qt.Orientation.Horizontal, central)
        self.slider.valueChanged.connect(self._show_frame)
        self.frame_label = QLabel(central)
        self.camera_box = QComboBox(central)
        self.camera_box.addItems(CAMERA_PRESETS)
        self.camera_box.currentTextChanged.connect(self._set_camera)
        controls.addWidget(self.play_button)
        controls.addWidget(self.slider, stretch=1)
        controls.addWidget(self.frame_label)
        controls.addWidget(QLabel("Camera", central))
        controls.addWidget(self.camera_box)
        layout.addLayout(controls)
        self.setCentralWidget(central)

        self.timer = QTimer(self)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)
        self.timer.timeout.connect(self._advance)

        self.scene: SkeletonScene | None = None
        self.set_motion(motion_provider())
        self.set_playing(True)

    # --- state --------------------------------------------------------------------------

    @property
    def frame(self) -> int:
        return self.slider.value()

    @property
    def playing(self) -> bool:
        return self.timer.isActive()

    def set_motion(self, motion: Motion) -> None:
        """Show a new clip from its first frame (the viewport's actors are rebuilt)."""
        self.viewport.clear()
        self.scene = SkeletonScene(
            self.viewport, motion, camera=self.camera_box.currentText() or "front"
        )
        self.timer.setInterval(max(1, round(1000.0 / motion.fps)))
        self.slider.blockSignals(True)
        self.slider.setRange(0, motion.num_frames - 1)
        self.slider.setValue(0)
        self.slider.blockSignals(False)
        self._show_frame(0)

    def set_playing(self, playing: bool) -> None:
        if playing:
            self.timer.start()
        else:
            self.timer.stop()
        self.play_button.blockSignals(True)
        self.play_button.setChecked(playing)
        self.play_button.blockSignals(False)
        self.play_button.setText("Pause" if playing else "Play")

    # --- slots --------------------------------------------------------------------------

    def _advance(self) -> None:
        self.slider.setValue((self.slider.value() + 1) % (self.slider.maximum() + 1))

    def _show_frame(self, i: int) -> None:
        assert self.scene is not None
        self.scene.set_frame(i)
        self.frame_label.setText(f"{i + 1:>4}/{self.scene.num_frames}")

    def _set_camera(self, preset: str) -> None:
        if self.scene is not None:
            self.scene.set_camera(preset)

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt override
        self.timer.stop()
        self.viewport.close()  # frees the VTK render window while its GL context exists
        super().closeEvent(event)


def _save_screenshot_when_drawn(window: MainWindow, path: Path) -> None:
    """Grab the whole window into ``path`` once the viewport has drawn a frame, then quit."""
    # frameSwapped: the viewport (a QOpenGLWidget) composed a frame; let that paint settle.
    # The fallback covers platforms where it never draws (Qt's offscreen platform).
    settle = QTimer(window, singleShot=True, interval=50)
    fallback = QTimer(window, singleShot=True, interval=_SCREENSHOT_FALLBACK_MS)

    grabbed = False

    def grab() -> None:
        nonlocal grabbed
        if grabbed:
            return
        grabbed = True
        settle.stop()
        fallback.stop()
        window.timer.stop()  # hold the frame that is about to be grabbed
        window.viewport.render()
        QApplication.processEvents()
        ok = window.grab().save(str(path))
        QApplication.instance().exit(0 if ok else 1)

    settle.timeout.connect(grab)
    fallback.timeout.connect(grab)
    fallback.start()
    window.viewport.frameSwapped.connect(settle.start, Qt.ConnectionType.SingleShotConnection)


def run_app(
    argv: list[str], make_motion: Callable[[], Motion], screenshot: str | None = None
) -> int:
    """Open the main window and run the Qt event loop; returns the exit code.

    With ``screenshot``, the window is saved to that PNG after its first frame is drawn
    and the app quits (exit code 1 if the file could not be written).
    """
    app = QApplication.instance() or QApplication(argv)
    window = MainWindow(make_motion)
    if screenshot is not None:
        path = Path(screenshot)
        path.parent.mkdir(parents=True, exist_ok=True)
        _save_screenshot_when_drawn(window, path)
    window.show()
    code = app.exec()
    window.close()
    return code
