"""File → Export video…: the options dialog and the export with a cancellable progress dialog.

The frames are rendered off-screen by `viewers.video.write_video` (the same scene code as
the viewport and as ``main.py render``) on the GUI thread; the progress dialog keeps the
window responsive and its Cancel button stops the export, leaving no partial file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QProgressDialog,
    QSpinBox,
    QWidget,
)

from core.motion import Motion
from viewers.skeleton_scene import CAMERA_PRESETS
from viewers.video import FORMATS, MAX_SIDE, VideoSettings, check_settings, write_video

SIZE_PRESETS: tuple[tuple[int, int], ...] = ((640, 480), (854, 480), (1280, 720), (1920, 1080))
CUSTOM = "custom"


@dataclass(frozen=True)
class VideoRequest:
    """What the options dialog returns: the settings and the container format."""

    settings: VideoSettings
    format: str = "mp4"


@dataclass(frozen=True)
class VideoSource:
    """What is being exported: the clip(s) on screen and how the screen draws them."""

    motions: tuple[Motion, ...]
    titles: tuple[str, ...] | None
    person_colours: tuple[tuple[str, ...] | None, ...] | None
    camera: str
    fps: float
    name: str  # suggested file name stem

    @property
    def num_frames(self) -> int:
        return max(m.num_frames for m in self.motions)


VideoOptionsChooser = Callable[[VideoSource, VideoRequest | None], VideoRequest | None]


class VideoExportDialog(QDialog):
    """Size (presets or custom), frame rate, format, camera and anti-aliasing."""

    def __init__(
        self, source: VideoSource, last: VideoRequest | None = None, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Export video")
        settings = last.settings if last is not None else VideoSettings(camera=source.camera)
        form = QFormLayout(self)
        self.size_box = QComboBox(self)
        for w, h in SIZE_PRESETS:
            self.size_box.addItem(f"{w} × {h}", f"{w}x{h}")
        self.size_box.addItem("Custom", CUSTOM)
        self.width_spin = _side_spin(self, settings.width)
        self.height_spin = _side_spin(self, settings.height)
        size_row = QHBoxLayout()
        size_row.addWidget(self.size_box)
        size_row.addWidget(self.width_spin)
        size_row.addWidget(QLabel("×", self))
        size_row.addWidget(self.height_spin)
        preset = self.size_box.findData(f"{settings.width}x{settings.height}")
        self.size_box.setCurrentIndex(preset if preset >= 0 else self.size_box.count() - 1)
        self.size_box.currentIndexChanged.connect(self._on_preset)
        self._on_preset()
        self.fps_spin = QDoubleSpinBox(self)
        self.fps_spin.setRange(1.0, 240.0)
        self.fps_spin.setDecimals(2)
        self.fps_spin.setValue(settings.fps or source.fps)
        self.fps_spin.setToolTip("Playback rate; every frame of the clip is written once")
        self.format_box = QComboBox(self)
        for fmt in FORMATS:
            self.format_box.addItem({"mp4": "MP4 (H.264)", "gif": "GIF"}[fmt], fmt)
        if last is not None:
            self.format_box.setCurrentIndex(self.format_box.findData(last.format))
        self.camera_box = QComboBox(self)
        self.camera_box.addItems(CAMERA_PRESETS)
        self.camera_box.setCurrentText(source.camera)
        self.antialias_box = QCheckBox("Smooth edges (slower)", self)
        self.antialias_box.setChecked(settings.antialias)
        frames = QLabel(f"{source.num_frames} frames", self)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel, self
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow("Size", size_row)
        form.addRow("Frame rate", self.fps_spin)
        form.addRow("Format", self.format_box)
        form.addRow("Camera", self.camera_box)
        form.addRow("", self.antialias_box)
        form.addRow("Length", frames)
        form.addRow(buttons)

    def _on_preset(self, *_args) -> None:
        data = self.size_box.currentData()
        custom = data == CUSTOM
        if not custom:
            width, height = (int(v) for v in data.split("x"))
            self.width_spin.setValue(width)
            self.height_spin.setValue(height)
        self.width_spin.setEnabled(custom)
        self.height_spin.setEnabled(custom)

    def request(self) -> VideoRequest:
        settings = VideoSettings(
            self.width_spin.value(),
            self.height_spin.value(),
            self.fps_spin.value(),
            self.camera_box.currentText(),
            self.antialias_box.isChecked(),
        )
        return VideoRequest(settings, self.format_box.currentData())


def video_options_dialog(parent: QWidget | None) -> VideoOptionsChooser:
    """The default options chooser: a modal `VideoExportDialog`."""

    def ask(source: VideoSource, last: VideoRequest | None) -> VideoRequest | None:
        dialog = VideoExportDialog(source, last, parent)
        try:
            return dialog.request() if dialog.exec() == QDialog.DialogCode.Accepted else None
        finally:
            dialog.deleteLater()

    return ask


def _side_spin(parent: QWidget, value: int) -> QSpinBox:
    spin = QSpinBox(parent)
    spin.setRange(16, MAX_SIDE)
    spin.setSingleStep(2)
    spin.setValue(value)
    return spin


class VideoExport:
    """One export with its `QProgressDialog`; `cancel` is what the dialog's button does."""

    def __init__(self, parent: QWidget | None, total: int, path: Path) -> None:
        self.dialog = QProgressDialog(f"Rendering {path.name}…", "Cancel", 0, total, parent)
        self.dialog.setWindowTitle("Export video")
        self.dialog.setWindowModality(Qt.WindowModality.WindowModal)
        self.dialog.setMinimumDuration(300)
        self.dialog.setAutoClose(False)
        self.dialog.setAutoReset(False)
        self.frame_written: Callable[[int, int], None] | None = None

    def cancel(self) -> None:
        self.dialog.cancel()

    @property
    def cancelled(self) -> bool:
        return self.dialog.wasCanceled()

    def progress(self, done: int, total: int) -> bool:
        self.dialog.setValue(done)
        if self.frame_written is not None:
            self.frame_written(done, total)
        QApplication.processEvents()
        return not self.dialog.wasCanceled()

    def run(self, source: VideoSource, path: Path, request: VideoRequest) -> bool:
        """Write the video; True when written, False when cancelled. Raises on failure."""
        try:
            return write_video(
                list(source.motions),
                path,
                request.settings,
                titles=source.titles,
                person_colours=source.person_colours,
                progress=self.progress,
            )
        finally:
            self.dialog.close()
            self.dialog.deleteLater()


def check_request(request: VideoRequest) -> None:
    """ValueError for settings the format cannot take (e.g. an odd MP4 size)."""
    check_settings(request.settings, request.format)


def with_suffix(path: str, fmt: str) -> Path:
    """``path`` ending in ``.fmt``: another video suffix is replaced, anything else kept."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix == f".{fmt}":
        return target
    if suffix.lstrip(".") in FORMATS:
        return target.with_suffix(f".{fmt}")
    return target.with_name(f"{target.name}.{fmt}")
