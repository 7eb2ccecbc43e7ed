"""`PlaybackBar`: play/pause, step, scrub, speed, loop mode, frame counter, camera and fit."""

from __future__ import annotations

from PySide6.QtCore import QSignalBlocker, Qt, QTimer, Signal
from PySide6.QtGui import QIcon
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QStyle,
    QToolButton,
    QWidget,
)

from app.state import MAX_SPEED, MIN_SPEED, AppState, LoopMode
from viewers.skeleton_scene import CAMERA_PRESETS


class PlaybackBar(QWidget):
    """The strip under the viewport. ``camera_chosen(str)`` asks for a camera preset (also
    when the current one is chosen again: it is re-applied); ``fit_requested()`` asks to
    fit the view to the clip."""

    camera_chosen = Signal(str)
    fit_requested = Signal()

    def __init__(self, state: AppState, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.state = state
        row = QHBoxLayout(self)
        row.setContentsMargins(4, 2, 4, 2)

        icon = self.style().standardIcon
        pixmaps = QStyle.StandardPixmap
        self._play_icon, self._pause_icon = icon(pixmaps.SP_MediaPlay), icon(pixmaps.SP_MediaPause)
        self.first_button = _tool_button(
            self, icon(pixmaps.SP_MediaSkipBackward), "First frame (Home)", state.first_frame
        )
        self.back_button = _tool_button(
            self, icon(pixmaps.SP_MediaSeekBackward), "Step back (Left)", lambda: state.step(-1)
        )
        self.play_button = QPushButton(self._play_icon, "Play", self)
        self.play_button.setCheckable(True)
        self.play_button.setToolTip("Play / pause (Space)")
        self.play_button.toggled.connect(state.set_playing)
        self.forward_button = _tool_button(
            self, icon(pixmaps.SP_MediaSeekForward), "Step forward (Right)", lambda: state.step(1)
        )
        self.last_button = _tool_button(
            self, icon(pixmaps.SP_MediaSkipForward), "Last frame (End)", state.last_frame
        )

        self.slider = QSlider(Qt.Orientation.Horizontal, self)
        self.slider.setToolTip("Scrub")
        self.slider.valueChanged.connect(self._on_scrub)
        self.frame_label = QLabel(self)
        self.frame_label.setMinimumWidth(70)
        self.frame_label.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)

        self.speed_spin = QDoubleSpinBox(self)
        self.speed_spin.setRange(MIN_SPEED, MAX_SPEED)
        self.speed_spin.setSingleStep(0.25)
        self.speed_spin.setDecimals(2)
        self.speed_spin.setSuffix("×")
        self.speed_spin.setToolTip("Playback speed")
        self.speed_spin.valueChanged.connect(state.set_speed)
        self.loop_box = QComboBox(self)
        for mode in LoopMode:
            self.loop_box.addItem(mode.value, mode.value)
        self.loop_box.setToolTip("At the last frame: loop, stop, or play backwards")
        self.loop_box.currentIndexChanged.connect(
            lambda i: state.set_loop_mode(self.loop_box.itemData(i))
        )
        self.camera_box = QComboBox(self)
        self.camera_box.addItems(CAMERA_PRESETS)
        self.camera_box.setToolTip("Camera preset; choose it again to re-apply it")
        self._camera_changed_to: str | None = None
        self.camera_box.currentTextChanged.connect(self._on_camera_changed)
        self.camera_box.activated.connect(self._on_camera_activated)
        self.fit_button = QToolButton(self)
        self.fit_button.setText("Fit")
        self.fit_button.setToolTip("Fit the view to every person and frame (F)")
        self.fit_button.clicked.connect(self.fit_requested)

        for widget in (self.first_button, self.back_button, self.play_button):
            row.addWidget(widget)
        row.addWidget(self.forward_button)
        row.addWidget(self.last_button)
        row.addWidget(self.slider, stretch=1)
        row.addWidget(self.frame_label)
        row.addWidget(QLabel("Speed", self))
        row.addWidget(self.speed_spin)
        row.addWidget(self.loop_box)
        row.addWidget(QLabel("Camera", self))
        row.addWidget(self.camera_box)
        row.addWidget(self.fit_button)

        state.frame_changed.connect(self._show_frame)
        state.clip_changed.connect(self._show_clip)
        state.playing_changed.connect(self._show_playing)
        state.speed_changed.connect(
            lambda v: _quietly(self.speed_spin, self.speed_spin.setValue, v)
        )
        state.loop_mode_changed.connect(self._show_loop_mode)
        self._show_clip(state.clip)
        self._show_playing(state.playing)
        _quietly(self.speed_spin, self.speed_spin.setValue, state.speed)
        self._show_loop_mode(state.loop_mode)

    def _on_camera_changed(self, preset: str) -> None:
        self._camera_changed_to = preset  # a user's pick is followed by `activated`
        QTimer.singleShot(0, self._forget_camera_change)
        self.camera_chosen.emit(preset)

    def _on_camera_activated(self, index: int) -> None:
        preset = self.camera_box.itemText(index)
        if preset == self._camera_changed_to:  # already asked for by the change itself
            self._camera_changed_to = None
            return
        self.camera_chosen.emit(preset)  # the current preset chosen again: re-apply it

    def _forget_camera_change(self) -> None:
        self._camera_changed_to = None

    def _on_scrub(self, frame: int) -> None:
        if self.state.num_frames:
            self.state.set_frame(frame)

    def _show_clip(self, _clip) -> None:
        with QSignalBlocker(self.slider):
            self.slider.setRange(0, max(self.state.num_frames - 1, 0))
        self._show_frame(self.state.frame)

    def _show_frame(self, frame: int) -> None:
        with QSignalBlocker(self.slider):
            self.slider.setValue(frame)
        total = self.state.num_frames
        self.frame_label.setText(f"{frame + 1:>4}/{total}" if total else "–")

    def _show_playing(self, playing: bool) -> None:
        with QSignalBlocker(self.play_button):
            self.play_button.setChecked(playing)
        self.play_button.setText("Pause" if playing else "Play")
        self.play_button.setIcon(self._pause_icon if playing else self._play_icon)

    def _show_loop_mode(self, mode: str) -> None:
        with QSignalBlocker(self.loop_box):
            self.loop_box.setCurrentIndex(self.loop_box.findData(str(mode)))


def _tool_button(parent: QWidget, icon: QIcon, tip: str, slot) -> QToolButton:
    button = QToolButton(parent)
    button.setIcon(icon)
    button.setToolTip(tip)
    button.clicked.connect(slot)
    return button


def _quietly(widget: QWidget, setter, value) -> None:
    with QSignalBlocker(widget):
        setter(value)
