"""`TrainingPanel`: train a model in the background and watch it learn.

The panel edits a `TrainingRequest` (data, persons, iterations, batch size, checkpoint
interval, run folder) and drives a `TrainingController`: Start, Pause / Continue, Stop (the
run saves a checkpoint), Resume run (continue a stopped run from its folder). Live
pyqtgraph plots show the D and G losses, D(real) and D(fake), iterations per second and,
when the run scores itself (`core.validation`), the validation Accuracy and FID_w of the
sampling weights and of the raw ones; a label shows the iteration and the time left. Preview asks the run for a fresh checkpoint
(or takes the folder's latest ``model.safetensors`` when nothing runs) and emits
``preview_requested(path)``, which the window turns into a sample in the viewport.

The data is the embedded synthetic data set or a prepared cache folder (``main.py prepare``,
picked with "Prepared cache…"): the request's ``data`` is then the folder, its ``train``
split is trained on, and the persons box offers only the cache's person count.

The Model box picks the model kind (`core.models.kinds`) and the ablation switches of the
paper's Tables 3–5 (`SWITCHES`: latent prior, generator tokens, positional encoding,
interaction, shared latent, discriminator pooling and its two-view loss); a switch that
does not apply to the kind or to the person count is disabled, its tooltip says why, and a
new run gets its default.

Plots are redrawn at most every `PLOT_INTERVAL_MS` (events may arrive much faster).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyqtgraph as pg
import torch
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from app.errors import ErrorReporter
from app.settings import LabSettings
from app.training import (
    TrainingController,
    TrainingRequest,
    TrainingStatus,
    can_resume,
    rate_and_eta,
    resumable_settings,
)
from core.data.cache import MANIFEST, read_manifest
from core.hardware import PRECISIONS, resolve_precision
from core.models.kernels import KERNELS

if TYPE_CHECKING:  # core.training is imported when a run starts, not with the window
    from core.training import Progress

PLOT_INTERVAL_MS = 250
RATE_WINDOW_S = 10.0  # iterations/s is measured over this much recent wall time
SYNTHETIC = "synthetic"
OPEN_CACHE = "__open__"
PERSON_CHOICES = (1, 2, 3, 4, 5)
FolderChooser = Callable[[str], str | None]  # (start folder) -> folder or None

_CURVES = {  # key: (plot, label, colour, dashed)
    "d_loss": ("losses", "D loss", "#0072B2", False),
    "g_loss": ("losses", "G loss", "#D55E00", False),
    "d_real": ("scores", "D(real)", "#009E73", False),
    "d_fake": ("scores", "D(fake)", "#CC79A7", True),
    "rate": ("rate", "iterations/s", "#404040", False),
    "val_accuracy": ("accuracy", "all classes", "#0072B2", False),
    "raw_val_accuracy": ("accuracy", "all classes, raw", "#D55E00", True),
    "val_worst_class_accuracy": ("accuracy", "worst class", "#009E73", False),
    "raw_val_worst_class_accuracy": ("accuracy", "worst class, raw", "#CC79A7", True),
    "val_fid_w": ("fid", "FID_w", "#0072B2", False),
    "raw_val_fid_w": ("fid", "FID_w, raw", "#D55E00", True),
    "val_fid_a": ("fid", "FID^a", "#009E73", False),  # several persons
    "raw_val_fid_a": ("fid", "FID^a, raw", "#CC79A7", True),
    # generated / real: Diversity of the recogniser features (core.validation) and, for
    # several persons, the median closest pair (core.person_separation)
    "val_diversity_ratio": ("ratios", "Diversity", "#0072B2", False),
    "raw_val_diversity_ratio": ("ratios", "Diversity, raw", "#D55E00", True),
    "val_closest_pair_ratio": ("ratios", "closest pair", "#009E73", False),
    "raw_val_closest_pair_ratio": ("ratios", "closest pair, raw", "#CC79A7", True),
}
_STEP_PLOTS = ("losses", "scores", "rate")  # a point every --log-every iterations: lines only
LOGGED_KEYS = tuple(k for k in _CURVES if k != "rate")  # from metrics.jsonl; the rate is ours
DEFAULT_EMA_DECAY = 0.0  # off until it is shown to help (docs/training.md)
DEFAULT_EVAL_EVERY = 500


def _count_spin(parent: QWidget, zero_text: str, tooltip: str) -> QSpinBox:
    """A spin box for a count of iterations or steps, 0 shown as ``zero_text``."""
    spin = QSpinBox(parent)
    spin.setRange(0, 1_000_000)
    spin.setSpecialValueText(zero_text)
    spin.setToolTip(tooltip)
    return spin


@dataclass(frozen=True)
class Switch:
    """An ablation switch of the Model box: a config field of ``kinds`` (``model``: of the
    kind's model config, else of `TrainingConfig`), its choices (the first is the default),
    whether it needs several persons, and its paper row."""

    field: str
    label: str
    choices: tuple
    kinds: tuple[str, ...]
    model: bool
    several_persons: bool
    paper: str


GAN_KINDS = ("actformer", "csgn")
SWITCHES = (
    Switch("prior", "Latent prior", ("gp", "gaussian"), GAN_KINDS, False, False,
           "gaussian: white-noise latents, Table 3 (1)"),
    Switch("tokens", "Generator tokens", ("vector", "graphconv"), ("actformer",), True, False,
           "graphconv: graph convolutions and graph upsampling, the T-Former kept, Table 3 (2)"),
    Switch("positional_encoding", "Positional encoding", ("factored", "independent",
           "sinusoidal"), ("actformer",), True, False,
           "sinusoidal: fixed, Table 3 (3) / Table 4 (8); independent (several persons): "
           "Table 4 (9)"),
    Switch("interaction", "Interaction", ("iformer", "concat"), ("actformer",), True, True,
           "concat: persons concatenated in one token, no I-Former, Table 5 (2)"),
    Switch("shared_latent", "Shared latent z", (True, False), ("actformer",), True, True,
           "off: one latent sequence per person, Table 5 (1)"),
    Switch("discriminator_pooling", "Discriminator", ("concat", "avg", "max", "attention",
           "concat+avg", "concat+max", "concat+attention"), GAN_KINDS, False, True,
           "avg / max / attention: one per-person discriminator, features pooled, Table 4 "
           "(5)-(7); concat+…: the concatenating one plus such a per-person one (this lab's)"),
    Switch("two_view_loss", "Two-view D loss", ("joint", "separate"), GAN_KINDS, False, True,
           "with concat+…: one hinge on the summed score (joint) or one per network "
           "(separate; this lab's)"),
)  # fmt: skip


def format_duration(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours} h {minutes:02d} min"
    if minutes:
        return f"{minutes} min {secs:02d} s"
    return f"{secs} s"


@dataclass(frozen=True)
class CacheInfo:
    """What a prepared cache's ``manifest.json`` says about the clips it trains on."""

    folder: str
    name: str
    classes: tuple[str, ...]
    persons: int
    split: str
    clips: int | None

    @classmethod
    def read(cls, folder: str) -> CacheInfo:
        """Raises ValueError naming the folder and what is missing when it is no cache
        (no folder, no manifest, no name/classes/persons in it, nothing to train on)."""
        manifest = read_manifest(folder)
        missing = [key for key in ("name", "classes", "persons") if not manifest.get(key)]
        if missing:
            raise ValueError(f"{folder}: {MANIFEST} has no {', '.join(missing)}")
        splits = manifest.get("splits") or {}
        split = "train" if "train" in splits else next(iter(splits), None)
        if split is None or ("train" not in splits and len(splits) > 1):
            raise ValueError(
                f"{folder}: no train split to train on (splits: {', '.join(splits) or 'none'})"
            )
        return cls(
            folder=folder,
            name=str(manifest["name"]),
            classes=tuple(str(c) for c in manifest["classes"]),
            persons=int(manifest["persons"]),
            split=split,
            clips=splits[split].get("clips"),
        )

    def describe(self) -> str:
        shown = ", ".join(self.classes[:6]) + (", …" if len(self.classes) > 6 else "")
        clips = f"{self.clips} {self.split} clips" if self.clips is not None else self.split
        people = f"{self.persons} person{'s' if self.persons != 1 else ''}"
        return f"{self.name} · {people} · {clips}\n{len(self.classes)} classes: {shown}"


class TrainingPanel(QWidget):
    """The Training dock.

    Args:
        controller: runs the training (its factory decides which model is trained).
        settings: remembers the last run folder and the last cache trained on.
        report_error: shows failures (bad folder, a folder that is no cache, a run that
            failed).
        ask_folder: returns a run folder chosen by the user (default: a `QFileDialog`).
        ask_cache_folder: returns a prepared cache folder chosen by the user (default: a
            `QFileDialog`).
    """

    preview_requested = Signal(str)  # path of a model.safetensors

    def __init__(
        self,
        controller: TrainingController,
        settings: LabSettings,
        report_error: ErrorReporter,
        ask_folder: FolderChooser | None = None,
        parent: QWidget | None = None,
        *,
        ask_cache_folder: FolderChooser | None = None,
    ) -> None:
        super().__init__(parent)
        self.controller = controller
        self.settings = settings
        self.report_error = report_error
        self.ask_folder = ask_folder or self._ask_folder
        self.ask_cache_folder = ask_cache_folder or self._ask_cache_folder
        self.cache: CacheInfo | None = None  # None: the synthetic data set
        self.series: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in _CURVES}
        self.total = 0
        self._rate_samples: list[tuple[float, int]] = []
        self._preview_pending = False
        self._dirty = False

        layout = QVBoxLayout(self)
        layout.addWidget(self._build_run_box())
        layout.addWidget(self._build_model_box())
        layout.addLayout(self._build_buttons())
        self.status_label = QLabel("not running", self)
        self.status_label.setWordWrap(True)
        self.status_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        layout.addWidget(self.status_label)
        self.plots = self._build_plots()
        for plot in self.plots.values():
            layout.addWidget(plot)
        layout.addStretch(1)

        self._plot_timer = QTimer(self, singleShot=True, interval=PLOT_INTERVAL_MS)
        self._plot_timer.timeout.connect(self.refresh_plots)
        controller.progress.connect(self._on_progress)
        controller.started.connect(self._on_started)
        controller.saved.connect(self._on_saved)
        controller.held.connect(lambda _: self._show_status(controller.status.value))
        controller.finished.connect(self._on_finished)
        controller.failed.connect(lambda message: self.report_error("Training failed", message))
        controller.note.connect(lambda message: self.report_error("Training goes on", message))
        controller.status_changed.connect(self._show_status)
        self._show_run_settings()
        self._show_status(controller.status.value)

    # --- building -----------------------------------------------------------------------

    def _build_run_box(self) -> QGroupBox:
        box = QGroupBox("Run", self)
        form = QFormLayout(box)
        self.data_box = QComboBox(box)
        self.data_box.setToolTip(
            "Training data: the embedded procedural data set or a prepared cache folder"
        )
        self.data_box.activated.connect(self._on_data_chosen)
        self.data_info = QLabel(box)
        self.data_info.setWordWrap(True)
        self.data_info.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.persons_box = QComboBox(box)
        self._show_data()
        self.iterations_spin = QSpinBox(box)
        self.iterations_spin.setRange(1, 10_000_000)
        self.iterations_spin.setValue(20_000)
        self.iterations_spin.setToolTip(
            "Total iterations (a run folder shows its own; for a resumed run: the new total)"
        )
        self.batch_spin = QSpinBox(box)
        self.batch_spin.setRange(1, 4096)
        self.batch_spin.setValue(64)
        self.checkpoint_spin = QSpinBox(box)
        self.checkpoint_spin.setRange(1, 1_000_000)
        self.checkpoint_spin.setValue(500)
        self.checkpoint_spin.setToolTip("Save a checkpoint every this many iterations")
        self.kernels_box = QComboBox(box)
        for name in KERNELS:
            self.kernels_box.addItem(name, name)
        self.kernels_box.setCurrentIndex(KERNELS.index("fast"))
        self.kernels_box.setToolTip(
            "fast: the optimised kernels, generator compiled (about a minute at the start); "
            "reference: the model files' plain operations. A resumed run keeps its own"
        )
        self.precision_box = QComboBox(box)
        for name in PRECISIONS:
            self.precision_box.addItem(name, name)
        auto = resolve_precision("auto", torch.device("cpu"))
        self.precision_box.setToolTip(
            f"auto: bf16 where the hardware runs it natively, else fp32 (here, on the CPU: "
            f"{auto.name}, {auto.reason}). A resumed run keeps its own"
        )
        self.folder_edit = QLineEdit(self.settings.training_folder or _new_run_folder(), box)
        self.folder_edit.setToolTip("Run folder: metrics.jsonl, model.safetensors, checkpoints")
        self.folder_edit.editingFinished.connect(self._show_run_settings)
        self.browse_button = QPushButton("…", box)
        self.browse_button.setToolTip("Choose the run folder")
        self.browse_button.clicked.connect(self._browse)
        folder_row = QHBoxLayout()
        folder_row.addWidget(self.folder_edit, stretch=1)
        folder_row.addWidget(self.browse_button)
        self.init_edit = QLineEdit(box)
        self.init_edit.setPlaceholderText("random initialisation")
        self.init_edit.setToolTip(
            "A model file (.safetensors) the new run's generator starts from: same model kind, "
            "config and actions; the persons may differ. Empty: random weights"
        )
        self.init_button = QPushButton("…", box)
        self.init_button.setToolTip("Choose the model to start from")
        self.init_button.clicked.connect(self._browse_init)
        self.warmup_spin = _count_spin(
            box, "none", "Iterations at the start that train the discriminator only, the "
            "generator held: for a run that starts from a model (GAN kinds)",
        )  # fmt: skip
        self.ramp_spin = _count_spin(
            box, "none", "Generator steps (after the D warm-up) over which its learning rate "
            "rises from 0 to the full rate: for a run that starts from a model (GAN kinds)",
        )  # fmt: skip
        init_row = QHBoxLayout()
        init_row.addWidget(self.init_edit, stretch=1)
        init_row.addWidget(self.init_button)
        form.addRow("Data", self.data_box)
        form.addRow(self.data_info)
        form.addRow("Persons", self.persons_box)
        form.addRow("Iterations", self.iterations_spin)
        form.addRow("Batch size", self.batch_spin)
        form.addRow("Checkpoint every", self.checkpoint_spin)
        self.ema_spin = QDoubleSpinBox(box)
        self.ema_spin.setRange(0.0, 0.9999)
        self.ema_spin.setDecimals(4)
        self.ema_spin.setSingleStep(0.001)
        self.ema_spin.setValue(DEFAULT_EMA_DECAY)
        self.ema_spin.setToolTip(
            "Decay of the generator's weight average that samples come from (0: the raw weights)"
        )
        self.eval_spin = _count_spin(
            box, "off", "Score the sampling weights (Accuracy, FID_w) on a validation split "
            "every this many iterations, where a recogniser fits the data (0: off)",
        )  # fmt: skip
        self.eval_spin.setValue(DEFAULT_EVAL_EVERY)
        form.addRow("Kernels", self.kernels_box)
        form.addRow("Precision", self.precision_box)
        form.addRow("Weight average", self.ema_spin)
        form.addRow("Score every", self.eval_spin)
        form.addRow("Folder", folder_row)
        form.addRow("Start from", init_row)
        form.addRow("D warm-up", self.warmup_spin)
        form.addRow("G rate ramp", self.ramp_spin)
        return box

    def _build_model_box(self) -> QGroupBox:
        from core.models.kinds import KINDS

        box = QGroupBox("Model", self)
        form = QFormLayout(box)
        self.model_box = QComboBox(box)
        for name, kind in KINDS.items():
            self.model_box.addItem(name, name)
            index = self.model_box.count() - 1
            self.model_box.setItemData(index, kind.description, Qt.ItemDataRole.ToolTipRole)
        self.model_box.setToolTip("The model kind to train (a resumed run keeps its own)")
        self.model_box.currentIndexChanged.connect(self._update_switches)
        form.addRow("Model", self.model_box)
        self.switch_widgets: dict[str, QComboBox | QCheckBox] = {}
        for switch in SWITCHES:
            if switch.field == "shared_latent":
                widget = QCheckBox("one z for all persons", box)
                widget.setChecked(True)
                widget.toggled.connect(self._update_switches)
            else:
                widget = QComboBox(box)
                for choice in switch.choices:
                    widget.addItem(str(choice), choice)
                widget.currentIndexChanged.connect(self._update_switches)
            self.switch_widgets[switch.field] = widget
            form.addRow(switch.label, widget)
        self.persons_box.currentIndexChanged.connect(self._update_switches)
        self._update_switches()
        return box

    def _build_buttons(self) -> QVBoxLayout:
        self.start_button = QPushButton("Start", self)
        self.start_button.setToolTip("Train a new model into the run folder")
        self.start_button.clicked.connect(lambda: self.start(resume=False))
        self.pause_button = QPushButton("Pause", self)
        self.pause_button.setCheckable(True)
        self.pause_button.setToolTip("Pause / continue the run in progress")
        self.pause_button.toggled.connect(self._on_pause_toggled)
        self.stop_button = QPushButton("Stop", self)
        self.stop_button.setToolTip("End the run after this iteration and save a checkpoint")
        self.stop_button.clicked.connect(self.stop)
        self.resume_button = QPushButton("Resume run", self)
        self.resume_button.setToolTip("Continue the stopped run in the folder")
        self.resume_button.clicked.connect(lambda: self.start(resume=True))
        self.preview_button = QPushButton("Preview", self)
        self.preview_button.setToolTip("Show a sample of the run's latest model in the viewport")
        self.preview_button.clicked.connect(self.preview)
        column = QVBoxLayout()
        first, second = QHBoxLayout(), QHBoxLayout()
        for button in (self.start_button, self.pause_button, self.stop_button):
            first.addWidget(button)
        for button in (self.resume_button, self.preview_button):
            second.addWidget(button)
        column.addLayout(first)
        column.addLayout(second)
        return column

    def _build_plots(self) -> dict[str, pg.PlotWidget]:
        plots = {}
        self.legends: dict[str, pg.LegendItem] = {}
        for name, title in (
            ("losses", "losses"),
            ("scores", "D(real), D(fake)"),
            ("rate", "iterations/s"),
            ("accuracy", "validation Accuracy (%)"),
            ("fid", "validation FID"),
            ("ratios", "generated / real"),  # Diversity; closest pair (several persons)
        ):
            plot = pg.PlotWidget(self, background="w", title=title)
            plot.setFixedHeight(150 if name == "rate" else 200)
            plot.setMenuEnabled(False)
            plot.showGrid(x=True, y=True, alpha=0.3)
            plot.setLabel("bottom", "iteration")
            if name != "rate":  # below the axis, where it hides no curve of the narrow dock
                legend = pg.LegendItem(colCount=2, labelTextSize="8pt", verSpacing=-6)
                plot.getPlotItem().layout.addItem(legend, 4, 1)
                self.legends[name] = legend
            if name not in _STEP_PLOTS:
                plot.setToolTip(
                    "Scores on the validation split. Solid: the sampling weights (the weight "
                    "average, when one is kept); dashed, 'raw': the raw weights (--eval-raw)."
                )
            if name == "fid":
                plot.setLogMode(y=True)
            if name == "ratios":  # 1: as varied / as far apart as real; near 0: collapse
                plot.addItem(pg.InfiniteLine(1.0, angle=0, pen=pg.mkPen("#909090")))
            plots[name] = plot
        self.curves: dict[str, pg.PlotDataItem] = {}
        for key, (plot, label, colour, dashed) in _CURVES.items():
            style = Qt.PenStyle.DashLine if dashed else Qt.PenStyle.SolidLine
            pen = pg.mkPen(colour, width=1.5, style=style)
            # scores come every --eval-every iterations: a point per score, so that the
            # first one (a line of one point draws nothing) is seen too
            marks = {} if plot in _STEP_PLOTS else dict(
                symbol="t" if dashed else "o", symbolSize=6, symbolBrush=colour, symbolPen=None
            )  # fmt: skip
            self.curves[key] = plots[plot].plot(pen=pen, **marks)
            if plot in self.legends:
                self.legends[plot].addItem(self.curves[key], label)
        return plots

    # --- commands -----------------------------------------------------------------------

    def request(self, resume: bool = False) -> TrainingRequest:
        """The request the controls describe."""
        return TrainingRequest(
            out_dir=Path(self.folder_edit.text().strip()).expanduser(),
            data=self.data_spec,
            persons=int(self.persons_box.currentData()),
            iterations=self.iterations_spin.value(),
            batch_size=self.batch_spin.value(),
            checkpoint_every=self.checkpoint_spin.value(),
            resume=resume,
            options={} if resume else self.training_options(),
            model=self.model_box.currentData(),
            model_options={} if resume else self.model_options(),
            init_generator=None if resume else self.init_generator(),
        )

    def init_generator(self) -> Path | None:
        """The model a new run starts from ('Start from'; None: random weights)."""
        text = self.init_edit.text().strip()
        return Path(text).expanduser() if text else None

    def training_options(self) -> dict:
        """The kernels, precision, weight average and scoring period chosen for a new run
        (a resumed run keeps its own)."""
        return {
            "kernels": self.kernels_box.currentData(),
            "precision": self.precision_box.currentData(),
            "ema_decay": self.ema_spin.value(),
            "eval_every": self.eval_spin.value(),
            **{
                field: spin.value()
                for field, spin in self._warm_start_spins().items()
                if spin.value() and self._has_discriminator()
            },
            **self._switch_values(model=False),
        }

    def model_options(self) -> dict:
        """The ablation switches of the model's config that apply and are switched away from
        their defaults (for a new run)."""
        return self._switch_values(model=True)

    def _switch_values(self, model: bool) -> dict:
        """The switches (of the model config, or else of `TrainingConfig`) that apply and
        are not at their default."""
        values = {}
        for switch in SWITCHES:
            value = _value(self.switch_widgets[switch.field])
            applies = switch.model == model and self.switch_applies(switch.field)
            if applies and value != switch.choices[0]:
                values[switch.field] = value
        return values

    def switch_applies(self, name: str) -> bool:
        """Whether ablation switch ``name`` applies to the chosen kind and person count (and
        the other switches: a shared latent only with I-Former interaction)."""
        return not self._why_not(next(s for s in SWITCHES if s.field == name))

    def _why_not(self, switch: Switch) -> str:
        """Why ``switch`` does not apply now ("" when it does)."""
        kind, persons = self.model_box.currentData(), self.persons_box.currentData() or 1
        if kind not in switch.kinds:
            return f"not a switch of {kind} (only of {', '.join(switch.kinds)})"
        if switch.several_persons and persons == 1:
            return "needs several persons"
        interaction = self.switch_widgets["interaction"]
        if switch.field == "shared_latent" and _value(interaction) == "concat":
            return "concatenated persons have one token stream, hence one latent"
        pooling = _value(self.switch_widgets["discriminator_pooling"])
        if switch.field == "two_view_loss" and "+" not in pooling:
            return "only for a two-view discriminator (concat+…)"
        return ""

    def _update_switches(self, *_) -> None:
        """Enable the switches that apply, with the paper row (or the reason) as tooltip;
        "independent" encodings only for several persons."""
        if not hasattr(self, "switch_widgets") or not hasattr(self, "model_box"):
            return
        idle = self.controller.status == TrainingStatus.IDLE
        single = (self.persons_box.currentData() or 1) == 1
        pe = self.switch_widgets["positional_encoding"]
        item = pe.model().item(pe.findData("independent"))
        item.setEnabled(not single)
        if single and pe.currentData() == "independent":
            _quietly_set(pe, pe.findData("factored"))
        for switch in SWITCHES:
            widget, why = self.switch_widgets[switch.field], self._why_not(switch)
            widget.setEnabled(idle and not why)
            widget.setToolTip(switch.paper + (f" — off here: {why}" if why else ""))
        self.model_box.setEnabled(idle)
        for spin in self._warm_start_spins().values():
            spin.setEnabled(idle and self._has_discriminator())

    def _has_discriminator(self) -> bool:
        return self.model_box.currentData() in GAN_KINDS

    def _warm_start_spins(self) -> dict[str, QSpinBox]:
        """The `TrainingConfig` fields of a GAN's start (0: off) and their spin boxes."""
        return {"d_warmup": self.warmup_spin, "g_lr_warmup": self.ramp_spin}

    def start(self, resume: bool = False) -> bool:
        """Start a new run (or resume the folder's); errors are reported. Returns whether
        training started."""
        if not self.folder_edit.text().strip():
            self.report_error("Cannot start training", "choose a run folder first")
            return False
        try:
            request = self.controller.start(self.request(resume))
        except (ValueError, OSError) as exc:
            self.report_error("Cannot start training", str(exc))
            return False
        self.settings.training_folder = str(request.out_dir)
        _quietly_set(self.persons_box, self.persons_box.findData(request.persons))
        self.clear_plots()
        self.total = request.iterations
        return True

    def pause(self) -> None:
        self.pause_button.setChecked(True)

    def resume(self) -> None:
        self.pause_button.setChecked(False)

    def _on_pause_toggled(self, paused: bool) -> None:
        if paused:
            self.controller.pause()
        else:
            self.controller.resume()
            self._rate_samples.clear()  # the pause is not training time
        self._show_status(self.controller.status.value)

    def stop(self) -> None:
        self.controller.stop()

    def preview(self) -> None:
        """A sample of the newest model: a running run writes a checkpoint first."""
        if self.controller.active and self.controller.save_soon():
            self._preview_pending = True
            self.status_label.setText(self.status_label.text() + " · saving a checkpoint…")
            return
        model = Path(self.folder_edit.text().strip()).expanduser() / "model.safetensors"
        if not model.is_file():
            self.report_error("Nothing to preview", f"{model} does not exist yet")
            return
        self.preview_requested.emit(str(model))

    # --- the data ----------------------------------------------------------------------

    @property
    def data_spec(self) -> str:
        """The request's ``data``: ``"synthetic"`` or the chosen cache folder."""
        return self.cache.folder if self.cache is not None else SYNTHETIC

    def set_data(self, spec: str) -> bool:
        """Train on ``spec`` (``"synthetic"`` or a prepared cache folder); a folder that is
        no cache is reported and the previous choice stays. Returns whether it was taken."""
        if spec == SYNTHETIC:
            self.cache = None
        else:
            try:
                self.cache = CacheInfo.read(spec)
            except (ValueError, OSError) as exc:
                self.report_error("Could not open the data set", str(exc))
                self._show_data()
                return False
            self.settings.training_cache = spec
        self._show_data()
        return True

    def _on_data_chosen(self, index: int) -> None:
        spec = self.data_box.itemData(index)
        if spec == OPEN_CACHE:
            start = self.cache.folder if self.cache else self.settings.training_cache
            folder = self.ask_cache_folder(start)
            if folder:
                self.set_data(folder)
            else:
                self._show_data()  # cancelled: back to the current choice
        elif spec and spec != self.data_spec:
            self.set_data(spec)

    def _ask_cache_folder(self, start: str) -> str | None:
        folder = QFileDialog.getExistingDirectory(
            self, f"Prepared cache (a folder with {MANIFEST})", start
        )
        return folder or None

    def _show_data(self) -> None:
        """The data choices (the current one selected), its description, and the person
        counts it allows: only the cache's, or any for the synthetic data set."""
        specs = [SYNTHETIC]
        for spec in (self.data_spec, self.settings.training_cache):
            if spec and spec not in specs:
                specs.append(spec)
        blocked = self.data_box.blockSignals(True)
        self.data_box.clear()
        for spec in specs:
            text = spec if spec == SYNTHETIC else os.path.basename(spec.rstrip("/\\")) or spec
            self.data_box.addItem(text, spec)
            self.data_box.setItemData(self.data_box.count() - 1, spec, Qt.ItemDataRole.ToolTipRole)
        self.data_box.insertSeparator(self.data_box.count())
        self.data_box.addItem("Prepared cache…", OPEN_CACHE)
        self.data_box.setCurrentIndex(self.data_box.findData(self.data_spec))
        self.data_box.blockSignals(blocked)
        if self.cache is None:
            self.data_info.setText("the embedded procedural data set")
        else:
            self.data_info.setText(self.cache.describe())

        choices = (self.cache.persons,) if self.cache is not None else PERSON_CHOICES
        current = self.persons_box.currentData()
        blocked = self.persons_box.blockSignals(True)
        self.persons_box.clear()
        for persons in choices:
            self.persons_box.addItem(str(persons), persons)
        self.persons_box.setCurrentIndex(max(self.persons_box.findData(current), 0))
        self.persons_box.blockSignals(blocked)
        self.persons_box.setToolTip(
            f"The cache holds {self.cache.persons}-person clips"
            if self.cache is not None
            else "Persons per clip of the synthetic data set"
        )
        self._update_switches()  # the switches that need several persons

    def _browse_init(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Start from model", self.init_edit.text() or str(Path.cwd()),
            "Models (*.safetensors)",
        )  # fmt: skip
        if path:
            self.init_edit.setText(path)

    def _ask_folder(self, start: str) -> str | None:
        folder = QFileDialog.getExistingDirectory(self, "Run folder", start)
        return folder or None

    def _browse(self) -> None:
        folder = self.ask_folder(self.folder_edit.text())
        if folder:
            self.folder_edit.setText(folder)
            self._show_run_settings()
            self._show_status(self.controller.status.value)

    def _show_run_settings(self) -> None:
        """A folder holding a stopped run shows that run's persons, iterations, batch size
        and checkpoint period, so that 'Resume run' continues it with its own settings unless
        they are changed here."""
        folder = self.folder_edit.text().strip()
        if not folder or self.controller.active:
            return
        spins = {
            "iterations": self.iterations_spin,
            "batch_size": self.batch_spin,
            "checkpoint_every": self.checkpoint_spin,
        }
        settings = resumable_settings(Path(folder).expanduser())
        for name, spin in spins.items():
            if name in settings:
                spin.setValue(settings[name])
        index = self.persons_box.findData(settings.get("persons"))
        if index >= 0:
            self.persons_box.setCurrentIndex(index)  # `_update_switches` enables the switches

    # --- controller → panel -------------------------------------------------------------

    def _on_started(self, first: int, total: int) -> None:
        self.total = total
        self._rate_samples = [(time.monotonic(), first)]
        # a resumed run's history (the log was cut back to the checkpoint), or the score of
        # the weights a new run started from (iteration 0)
        if first > 0 or self.controller.request.init_generator is not None:
            from viewers.training_plot import read_metrics  # matplotlib: only when needed

            try:
                rows = read_metrics(self.controller.request.out_dir)
            except (OSError, ValueError):
                rows = []
            for row in rows:
                self._append(row["iteration"], row, rate=None)
            self.refresh_plots()
        self._show_status(self.controller.status.value)

    def _on_progress(self, event: Progress) -> None:
        now = time.monotonic()
        self._rate_samples.append((now, event.iteration))
        while len(self._rate_samples) > 2 and now - self._rate_samples[0][0] > RATE_WINDOW_S:
            self._rate_samples.pop(0)
        self.total = event.total
        rate, _ = rate_and_eta(self._rate_samples, event.total)
        self._append(event.iteration, event.to_dict(), rate)
        if event.validation is not None:
            self._append(event.iteration, event.validation, rate=None)
        self._show_status(self.controller.status.value)
        if not self._plot_timer.isActive():
            self._plot_timer.start()

    def _append(self, iteration: int, values: dict, rate: float | None) -> None:
        """One ``metrics.jsonl`` row: a step's losses and scores, or a validation row."""
        for key in LOGGED_KEYS:
            if key not in values:
                continue
            xs, ys = self.series[key]
            xs.append(float(iteration))
            scale = 100.0 if key.endswith("accuracy") else 1.0
            ys.append(scale * float(values[key]))
        if rate is not None:
            xs, ys = self.series["rate"]
            xs.append(float(iteration))
            ys.append(rate)
        self._dirty = True

    def _on_saved(self, iteration: int) -> None:
        if self._preview_pending:
            self._preview_pending = False
            self.preview_requested.emit(str(self.controller.request.out_dir / "model.safetensors"))

    def _on_finished(self, iteration: int, checkpointed: bool) -> None:
        with_pending = self._preview_pending
        self._preview_pending = False
        self.refresh_plots()
        self.pause_button.setChecked(False)
        self._show_status(TrainingStatus.IDLE.value)
        if with_pending and checkpointed:
            self.preview()

    def clear_plots(self) -> None:
        for xs, ys in self.series.values():
            xs.clear()
            ys.clear()
        self._rate_samples.clear()
        self._dirty = True
        self.refresh_plots()

    def refresh_plots(self) -> None:
        """Redraw the curves from the points received so far."""
        if not self._dirty:
            return
        self._dirty = False
        for key, curve in self.curves.items():
            xs, ys = self.series[key]
            curve.setData(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))

    def point_count(self, key: str) -> int:
        """How many points curve ``key`` (a `_CURVES` key) shows."""
        x, _ = self.curves[key].getData()
        return 0 if x is None else len(x)

    def _show_status(self, status: str) -> None:
        status = TrainingStatus(status)
        active = status != TrainingStatus.IDLE
        folder = self.folder_edit.text().strip()
        self.start_button.setEnabled(not active)
        self.resume_button.setEnabled(not active and bool(folder) and can_resume(folder))
        self.pause_button.setEnabled(status in (TrainingStatus.RUNNING, TrainingStatus.PAUSED))
        self.stop_button.setEnabled(active and status != TrainingStatus.STOPPING)
        self.pause_button.setText("Continue" if status == TrainingStatus.PAUSED else "Pause")
        self._update_switches()
        for widget in (
            self.data_box,
            self.persons_box,
            self.iterations_spin,
            self.batch_spin,
            self.checkpoint_spin,
            self.folder_edit,
            self.browse_button,
        ):
            widget.setEnabled(not active)
        iteration = self.controller.last_iteration
        if status == TrainingStatus.IDLE:
            text = f"not running (last iteration {iteration})" if iteration else "not running"
        elif status == TrainingStatus.STARTING:
            text = "starting: building the data set and the models…"
        else:
            rate, eta = rate_and_eta(self._rate_samples, self.total)
            speed = f"{rate:.2f} it/s" if rate is not None else "– it/s"
            text = f"{status.value}: iteration {iteration}/{self.total} · {speed}"
            if status == TrainingStatus.RUNNING:
                text += f" · ETA {format_duration(eta)}"
        self.status_label.setText(text)


def _new_run_folder() -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return str(Path.home() / "ActFormerRuns" / f"run-{stamp}")


def _value(widget: QComboBox | QCheckBox):
    return widget.isChecked() if isinstance(widget, QCheckBox) else widget.currentData()


def _quietly_set(box: QComboBox, index: int) -> None:
    if index >= 0:
        blocked = box.blockSignals(True)
        box.setCurrentIndex(index)
        box.blockSignals(blocked)
