"""`GenerationPanel`: model, action, persons, seed, length-scales, frames, grid, interpolation.

Every control writes its field of the `AppState` at once (the `ClipGenerator` debounces and
resamples); every state signal is mirrored back into the controls with their signals
blocked, so the panel and the state never ping-pong.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QSignalBlocker, Qt
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledDoubleSlider

from app.errors import ErrorReporter
from app.models import (
    ModelLoadError,
    default_persons,
    default_source,
    describe,
    display_name,
    load_model,
    person_choices,
)
from app.settings import LabSettings
from app.state import MAX_GRID, MAX_SEED, AppState
from core.prior import LengthScaleSpectrum
from core.sampling import available_default_persons

OPEN_ITEM = "__open__"
PathChooser = Callable[[], str | None]


class GenerationPanel(QWidget):
    """The left-hand controls of the lab window.

    Args:
        state: the `AppState` this panel edits.
        settings: where recent model files are remembered.
        report_error: shows (or, in tests, records) failures such as a bad model file.
        ask_model_path: returns a model file chosen by the user, or None (default: a
            `QFileDialog`); injectable so tests never block on a dialog.
    """

    def __init__(
        self,
        state: AppState,
        settings: LabSettings,
        report_error: ErrorReporter,
        ask_model_path: PathChooser | None = None,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.state = state
        self.settings = settings
        self.report_error = report_error
        self.ask_model_path = ask_model_path or self._ask_model_path
        self._random = random.Random()

        layout = QVBoxLayout(self)
        layout.addWidget(self._build_model_box())
        layout.addWidget(self._build_action_box(), stretch=1)
        layout.addWidget(self._build_sampling_box())
        layout.addWidget(self._build_spectrum_box())
        layout.addWidget(self._build_interpolation_box())

        state.model_changed.connect(self._on_model)
        state.action_changed.connect(self._show_action)
        state.seed_changed.connect(lambda v: _quietly(self.seed_spin, self.seed_spin.setValue, v))
        state.frames_changed.connect(
            lambda v: _quietly(self.frames_spin, self.frames_spin.setValue, v)
        )
        state.grid_count_changed.connect(
            lambda v: _quietly(self.grid_spin, self.grid_spin.setValue, v)
        )
        state.spectrum_changed.connect(self._show_spectrum)
        state.interpolate_changed.connect(
            lambda v: _quietly(self.interpolation_box, self.interpolation_box.setChecked, v)
        )
        state.seed_b_changed.connect(
            lambda v: _quietly(self.seed_b_spin, self.seed_b_spin.setValue, v)
        )
        state.blend_changed.connect(
            lambda v: _quietly(self.blend_slider, self.blend_slider.setValue, v)
        )
        self._show_all()

    # --- building -----------------------------------------------------------------------

    def _build_model_box(self) -> QGroupBox:
        box = QGroupBox("Model", self)
        form = QFormLayout(box)
        self.model_box = QComboBox(box)
        self.model_box.setToolTip("The generator to sample from; Open… loads a model file")
        self.model_box.activated.connect(self._on_model_chosen)
        self.persons_box = QComboBox(box)
        self.persons_box.setToolTip("Persons per sample: switches to the default model for it")
        self.persons_box.activated.connect(self._on_persons_chosen)
        self.model_info = QLabel(box)
        self.model_info.setWordWrap(True)
        self.model_info.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        form.addRow("Model", self.model_box)
        form.addRow("Persons", self.persons_box)
        form.addRow(self.model_info)
        return box

    def _build_action_box(self) -> QGroupBox:
        box = QGroupBox("Action", self)
        column = QVBoxLayout(box)
        self.action_filter = QLineEdit(box)
        self.action_filter.setPlaceholderText("Filter actions…")
        self.action_filter.setClearButtonEnabled(True)
        self.action_filter.textChanged.connect(self._filter_actions)
        self.action_filter.returnPressed.connect(self._pick_single_match)
        self.action_list = QListWidget(box)
        self.action_list.currentItemChanged.connect(self._on_action_chosen)
        column.addWidget(self.action_filter)
        column.addWidget(self.action_list)
        return box

    def _build_sampling_box(self) -> QGroupBox:
        box = QGroupBox("Sampling", self)
        form = QFormLayout(box)
        self.seed_spin = QSpinBox(box)
        self.seed_spin.setRange(0, MAX_SEED)
        self.seed_spin.valueChanged.connect(self.state.set_seed)
        self.new_seed_button = QPushButton("New seed", box)
        self.new_seed_button.clicked.connect(self.new_seed)
        seed_row = QHBoxLayout()
        seed_row.addWidget(self.seed_spin, stretch=1)
        seed_row.addWidget(self.new_seed_button)
        self.frames_spin = QSpinBox(box)
        self.frames_spin.setToolTip("Clip length in frames (at most the model's window)")
        self.frames_spin.valueChanged.connect(self._on_frames)
        self.grid_spin = QSpinBox(box)
        self.grid_spin.setRange(1, MAX_GRID)
        self.grid_spin.setToolTip("Samples side by side: seeds seed, seed + 1, …")
        self.grid_spin.valueChanged.connect(self.state.set_grid_count)
        form.addRow("Seed", seed_row)
        form.addRow("Frames", self.frames_spin)
        form.addRow("Samples", self.grid_spin)
        return box

    def _build_spectrum_box(self) -> QGroupBox:
        box = self.spectrum_box = QGroupBox("GP length-scales", self)
        form = QFormLayout(box)
        self.min_spin = _scale_spin(box, 0.01, 1000.0, "shortest length-scale (frames)")
        self.max_spin = _scale_spin(box, 0.01, 1000.0, "longest length-scale (frames)")
        self.multiplier_spin = _scale_spin(box, 0.01, 100.0, "all length-scales times this")
        for spin, name in (
            (self.min_spin, "minimum"),
            (self.max_spin, "maximum"),
            (self.multiplier_spin, "multiplier"),
        ):
            spin.valueChanged.connect(
                lambda value, name=name: self._on_spectrum_edited(name, value)
            )
        self.reset_spectrum_button = QPushButton("Reset", box)
        self.reset_spectrum_button.setToolTip("The model's default spectrum")
        self.reset_spectrum_button.clicked.connect(self.state.reset_spectrum)
        self.spectrum_plot = pg.PlotWidget(box, background="w")
        self.spectrum_plot.setFixedHeight(130)
        self.spectrum_plot.setMenuEnabled(False)
        self.spectrum_plot.setMouseEnabled(x=False, y=False)
        self.spectrum_plot.setLabel("left", "length-scale")
        self.spectrum_plot.setLabel("bottom", "channel")
        self.spectrum_curve = self.spectrum_plot.plot(pen=pg.mkPen("#0072B2", width=2))
        form.addRow("Minimum", self.min_spin)
        form.addRow("Maximum", self.max_spin)
        form.addRow("Multiplier", self.multiplier_spin)
        form.addRow(self.spectrum_plot)
        form.addRow(self.reset_spectrum_button)
        return box

    def _build_interpolation_box(self) -> QGroupBox:
        self.interpolation_box = box = QGroupBox("Interpolate to seed B", self)
        box.setCheckable(True)
        box.setChecked(False)
        box.setToolTip("Blend each sample's latent with the latent of seed B (+ i)")
        box.toggled.connect(self.state.set_interpolate)
        form = QFormLayout(box)
        self.seed_b_spin = QSpinBox(box)
        self.seed_b_spin.setRange(0, MAX_SEED)
        self.seed_b_spin.valueChanged.connect(self.state.set_seed_b)
        self.blend_slider = QLabeledDoubleSlider(Qt.Orientation.Horizontal, box)
        self.blend_slider.setRange(0.0, 1.0)
        self.blend_slider.setDecimals(2)
        self.blend_slider.setSingleStep(0.01)
        self.blend_slider.valueChanged.connect(self.state.set_blend)
        form.addRow("Seed B", self.seed_b_spin)
        form.addRow("Blend", self.blend_slider)
        return box

    # --- model --------------------------------------------------------------------------

    def open_model(self, source: str) -> bool:
        """Load ``source`` and make it the state's model; on failure the error is reported
        and the previous model stays. Returns whether the model was loaded."""
        try:
            sampler = load_model(source)
        except ModelLoadError as exc:
            self.report_error("Could not load the model", str(exc))
            self._show_models()
            return False
        if default_persons(source) is None:
            self.settings.add_recent_model(source)
        self.state.set_model(sampler, source)
        return True

    def _ask_model_path(self) -> str | None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open a model", "", "Generator models (*.safetensors);;All files (*)"
        )
        return path or None

    def _on_model_chosen(self, index: int) -> None:
        source = self.model_box.itemData(index)
        if source == OPEN_ITEM:
            path = self.ask_model_path()
            if path:
                self.open_model(path)
            else:
                self._show_models()
        elif source and source != self.state.model_source:
            self.open_model(source)

    def _on_persons_chosen(self, index: int) -> None:
        persons = self.persons_box.itemData(index)
        sampler = self.state.sampler
        if sampler is None or persons == sampler.persons:
            return
        self.open_model(default_source(persons))

    def _on_model(self, _sampler) -> None:
        self._show_models()
        self._show_actions()
        self._show_frames_range()
        self._show_spectrum(self.state.spectrum)

    # --- controls → state ---------------------------------------------------------------

    def _on_action_chosen(self, item: QListWidgetItem | None, _previous=None) -> None:
        if item is not None:
            self.state.set_action(item.text())

    def _filter_actions(self, text: str) -> None:
        needle = text.strip().lower()
        for row in range(self.action_list.count()):
            item = self.action_list.item(row)
            item.setHidden(needle not in item.text().lower())

    def _pick_single_match(self) -> None:
        visible = [
            self.action_list.item(r)
            for r in range(self.action_list.count())
            if not self.action_list.item(r).isHidden()
        ]
        if len(visible) == 1:
            self.action_list.setCurrentItem(visible[0])

    def new_seed(self) -> None:
        seed = self.state.seed
        while seed == self.state.seed:
            seed = self._random.randrange(0, 100_000)
        self.state.set_seed(seed)

    def _on_frames(self, frames: int) -> None:
        if self.state.sampler is not None:
            self.state.set_frames(frames)

    def _on_spectrum_edited(self, name: str, value: float) -> None:
        """One field was edited: the other two keep their exact values (the spin boxes show
        them rounded to 3 decimals, so they are not read back)."""
        current = self.state.spectrum
        if current is None:
            current = LengthScaleSpectrum(
                self.min_spin.value(), self.max_spin.value(), self.multiplier_spin.value()
            )
        spectrum = replace(current, **{name: value})
        try:
            self.state.set_spectrum(spectrum)
        except ValueError as exc:
            self.report_error("Invalid length-scales", str(exc))
            self._show_spectrum(self.state.spectrum)

    # --- state → controls ---------------------------------------------------------------

    def _show_all(self) -> None:
        self._on_model(self.state.sampler)
        _quietly(self.seed_spin, self.seed_spin.setValue, self.state.seed)
        _quietly(self.grid_spin, self.grid_spin.setValue, self.state.grid_count)
        _quietly(self.interpolation_box, self.interpolation_box.setChecked, self.state.interpolate)
        _quietly(self.seed_b_spin, self.seed_b_spin.setValue, self.state.seed_b)
        _quietly(self.blend_slider, self.blend_slider.setValue, self.state.blend)

    def _show_models(self) -> None:
        state = self.state
        with QSignalBlocker(self.model_box):
            self.model_box.clear()
            sources = [default_source(p) for p in available_default_persons()]
            if state.model_source and state.model_source not in sources:
                sources.append(state.model_source)
            sources += [p for p in self.settings.recent_models if p not in sources]
            for source in sources:
                self.model_box.addItem(display_name(source), source)
                self.model_box.setItemData(
                    self.model_box.count() - 1, source, Qt.ItemDataRole.ToolTipRole
                )
            self.model_box.insertSeparator(self.model_box.count())
            self.model_box.addItem("Open…", OPEN_ITEM)
            current = self.model_box.findData(state.model_source)
            self.model_box.setCurrentIndex(max(current, 0) if state.model_source else -1)
        with QSignalBlocker(self.persons_box):
            self.persons_box.clear()
            for persons in person_choices(state.sampler):
                self.persons_box.addItem(str(persons), persons)
            if state.sampler is not None:
                self.persons_box.setCurrentIndex(self.persons_box.findData(state.sampler.persons))
        self.model_info.setText(describe(state.sampler) if state.sampler else "no model loaded")
        for widget in (self.persons_box, self.action_list, self.seed_spin, self.frames_spin):
            widget.setEnabled(state.sampler is not None)
        gp = state.sampler is not None and state.sampler.noise_kind == "gp"
        self.spectrum_box.setEnabled(gp)
        self.spectrum_box.setToolTip("" if gp or state.sampler is None else
                                     "this model draws plain Gaussian noise: no length-scales")  # fmt: skip

    def _show_actions(self) -> None:
        with QSignalBlocker(self.action_list):
            self.action_list.clear()
            if self.state.sampler is not None:
                self.action_list.addItems(list(self.state.sampler.class_names))
        self._filter_actions(self.action_filter.text())
        self._show_action(self.state.action)

    def _show_action(self, action: str) -> None:
        matches = self.action_list.findItems(action, Qt.MatchFlag.MatchExactly)
        with QSignalBlocker(self.action_list):
            if matches:
                self.action_list.setCurrentItem(matches[0])
                self.action_list.scrollToItem(matches[0])

    def _show_frames_range(self) -> None:
        with QSignalBlocker(self.frames_spin):
            self.frames_spin.setRange(1, self.state.model_frames)
            self.frames_spin.setValue(self.state.frames)

    def _show_spectrum(self, spectrum: LengthScaleSpectrum | None) -> None:
        if spectrum is None:
            self.spectrum_curve.setData([], [])
            return
        for spin, value in (
            (self.min_spin, spectrum.minimum),
            (self.max_spin, spectrum.maximum),
            (self.multiplier_spin, spectrum.multiplier),
        ):
            _quietly(spin, spin.setValue, value)
        channels = self.state.sampler.latent_channels if self.state.sampler else 1
        self.spectrum_curve.setData(np.arange(channels), spectrum.values(channels))


def _scale_spin(parent: QWidget, low: float, high: float, tip: str) -> QDoubleSpinBox:
    spin = QDoubleSpinBox(parent)
    spin.setRange(low, high)
    spin.setDecimals(3)
    spin.setSingleStep(0.5)
    spin.setKeyboardTracking(False)  # commit typed numbers on Enter / focus-out, not per key
    spin.setToolTip(tip)
    return spin


def _quietly(widget: QWidget, setter, value) -> None:
    """Call ``setter(value)`` without ``widget`` emitting change signals."""
    with QSignalBlocker(widget):
        setter(value)
