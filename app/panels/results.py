"""The Results tab: the full evaluation (`core.evaluation.evaluate`) of the loaded model.

`ResultsPanel` runs the protocol for the lab's model on an `EvaluationRunner` (a worker
`QThread`, with progress and Cancel) and shows the report: the summary table (Accuracy,
FID_w, FID_m, FID^a, Diversity, Multimodality, the generated samples beside the real
reference), the nearest-training-clip check, and per-class Accuracy and FID_m as bar
charts. A click on a class's bar makes it the lab's action (the Generation panel shows it).

Reports written by ``main.py evaluate --out FILE`` open in the same view (Open report…);
one of another model (other persons, actions or data set) is refused with a one-line
error and the view keeps what it showed.

What the evaluation is measured against is an `EvaluationInputs`, made for a model by an
injectable factory: by default, as ``main.py evaluate`` does, the recogniser chosen in the
tab (the embedded one for the model's persons, or a file; the single-person one for FID^a)
and the real data chosen there: the synthetic held-out set (seed 1) as the real data and
the synthetic training set (seed 0) for the nearest-training-clip check, or a prepared
cache's ``test`` and ``train`` splits (``main.py evaluate --data CACHE``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QObject, Qt, QThread, Signal, Slot
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.errors import ErrorReporter
from app.models import display_name
from app.state import AppState
from core.data.dataset import SYNTHETIC_CLIPS_PER_ACTION, MotionDataset
from core.evaluation import most_taken_for
from core.sampling import MotionSampler
from core.schema import read_json_file

DEFAULT_PER_CLASS = 20  # samples per class (the protocol's 100 takes minutes on a laptop)
CONFUSION_SHARE = 0.1  # a class's samples taken for one other class this often are listed
DEFAULT_REPEATS = 20
DEFAULT_REAL_CLIPS = 16  # per action (the protocol's 64 takes minutes on two cores)
GENERATED_COLOUR, REAL_COLOUR = "#0072B2", "#B0B0B0"
STAGES = {"generating": "generating samples", "features": "recogniser features",
          "memorisation": "nearest training clips"}  # fmt: skip
# The summary table: (row title, key in a set's metrics, how a value is shown)
METRIC_ROWS: tuple[tuple[str, str, str], ...] = (
    ("Accuracy (%) ↑", "accuracy", "percent"),
    ("FID_w ↓", "fid_w", "number"),
    ("FID_m ↓", "fid_m", "number"),
    ("FID^a ↓", "fid_a", "number"),
    ("Diversity →", "diversity", "interval"),
    ("Multimodality →", "multimodality", "interval"),
)
REPORT_FIELDS = ("class_names", "persons", "dataset", "generated", "real")
OPEN_ITEM = "Open…"


class ReportError(ValueError):
    """A file that is not an evaluation report, or the report of another model."""


@dataclass(frozen=True)
class EvaluationInputs:
    """What a model is evaluated against (see `core.evaluation.evaluate`)."""

    recognizer: object  # core.recognition.TrainedRecognizer
    real: MotionDataset
    training: MotionDataset | None = None
    single_person_recognizer: object | None = None


@dataclass(frozen=True)
class EvaluationSettings:
    """``per_class`` generated samples per class, ``repeats`` draws of the Diversity and
    Multimodality, the latent ``seed``; ``real_clips`` per action in the synthetic real and
    training sets (`SYNTHETIC_CLIPS_PER_ACTION`, the protocol's, by default)."""

    per_class: int = DEFAULT_PER_CLASS
    repeats: int = DEFAULT_REPEATS
    seed: int = 0
    real_clips: int = SYNTHETIC_CLIPS_PER_ACTION
    data: str = "synthetic"  # or a cache folder of `main.py prepare` (test + train splits)
    recognizer: str = "default"  # or a recogniser .safetensors


InputsFactory = Callable[[MotionSampler, EvaluationSettings], EvaluationInputs]


def default_inputs(sampler: MotionSampler, settings: EvaluationSettings) -> EvaluationInputs:
    """As ``main.py evaluate --data D --recognizer R`` with the tab's choices (synthetic
    data: ``settings.real_clips`` clips per action); raises ValueError saying what is
    missing or wrong, naming the file."""
    from core.recognition import (
        default_recognizer_path,
        load_recognizer,
        real_data,
        resolve_recognizer,
    )

    persons = sampler.persons
    recognizer = resolve_recognizer(settings.recognizer, persons)
    training, real = real_data(settings.data, persons, clips_per_action=settings.real_clips)
    single_path = default_recognizer_path(1)
    single = load_recognizer(single_path) if persons > 1 and single_path.is_file() else None
    return EvaluationInputs(recognizer, real, training, single_person_recognizer=single)


def run_evaluation(
    sampler: MotionSampler,
    inputs: EvaluationInputs,
    settings: EvaluationSettings,
    on_progress: Callable[[str, int, int], None] | None = None,
) -> dict:
    """`core.evaluation.evaluate` of ``sampler`` with ``inputs`` and ``settings``."""
    from core.evaluation import evaluate

    return evaluate(
        sampler,
        inputs.recognizer,
        inputs.real,
        per_class=settings.per_class,
        repeats=settings.repeats,
        single_person_recognizer=inputs.single_person_recognizer,
        seed=settings.seed,
        training=inputs.training,
        on_progress=on_progress,
    )


# --- reports ----------------------------------------------------------------------------


def read_report(path: str | Path) -> dict:
    """An evaluation report (``main.py evaluate --out``); raises `ReportError` naming the
    file and what is wrong."""
    path = Path(path)
    report = read_json_file(path, ReportError, what="evaluation report", allow_nan=True)
    if not isinstance(report, dict):
        raise ReportError(f"{path}: not an evaluation report (a JSON object is expected)")
    missing = [key for key in REPORT_FIELDS if key not in report]
    if missing:
        raise ReportError(f"{path}: not an evaluation report (no {', '.join(missing)})")
    for key in ("generated", "real"):
        if not isinstance(report[key], dict) or "per_class" not in report[key]:
            raise ReportError(f"{path}: not an evaluation report ('{key}' has no per_class)")
    return report


def report_mismatch(report: dict, sampler: MotionSampler) -> str | None:
    """How ``report`` is of another model than ``sampler`` (persons, actions, data set),
    in a few words; None when it is of this one's kind."""
    diffs = []
    if report["persons"] != sampler.persons:
        diffs.append(f"{report['persons']} person(s), the model {sampler.persons}")
    if list(report["class_names"]) != list(sampler.class_names):
        diffs.append(
            f"{len(report['class_names'])} classes ({', '.join(report['class_names'][:3])}…), "
            f"the model {len(sampler.class_names)} ({', '.join(sampler.class_names[:3])}…)"
        )
    dataset = sampler.info.get("dataset")
    if dataset and report["dataset"] != dataset:
        diffs.append(f"data set {report['dataset']}, the model's {dataset}")
    return "; ".join(diffs) or None


# --- the worker -------------------------------------------------------------------------


class EvaluationCancelled(Exception):
    """Raised from the progress callback to stop an evaluation."""


class _Worker(QObject):
    progress = Signal(str, int, int)
    finished = Signal(object)  # the report (dict)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(self, job: Callable[[Callable[[str, int, int], None]], dict]) -> None:
        super().__init__()
        self.job = job
        self.stop = False

    def _progress(self, stage: str, done: int, total: int) -> None:
        if self.stop:
            raise EvaluationCancelled
        self.progress.emit(stage, done, total)

    @Slot()
    def run(self) -> None:
        try:
            result = self.job(self._progress)
        except EvaluationCancelled:
            self.cancelled.emit()
        except Exception as exc:  # noqa: BLE001 - any failure is reported; the app goes on
            self.failed.emit(str(exc) or type(exc).__name__)
        else:
            self.finished.emit(result)


class EvaluationRunner(QObject):
    """Runs one evaluation at a time, on a worker thread (``threaded=False``: on the
    calling thread, for tests). Signals: ``progress(stage, done, total)``,
    ``finished(report)``, ``failed(message)``, ``cancelled()``; ``running`` meanwhile."""

    progress = Signal(str, int, int)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(self, threaded: bool = True, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.threaded = threaded
        self._thread: QThread | None = None
        self._worker: _Worker | None = None

    @property
    def running(self) -> bool:
        return self._worker is not None

    def start(self, job: Callable[[Callable[[str, int, int], None]], dict]) -> None:
        """Run ``job(on_progress) → report``."""
        if self.running:
            raise RuntimeError("an evaluation is running")
        worker = self._worker = _Worker(job)
        worker.progress.connect(self.progress)
        worker.finished.connect(self._done)
        worker.finished.connect(self.finished)
        worker.failed.connect(self._done)
        worker.failed.connect(self.failed)
        worker.cancelled.connect(self._done)
        worker.cancelled.connect(self.cancelled)
        if not self.threaded:
            worker.run()
            return
        thread = self._thread = QThread(self)
        thread.setObjectName("evaluation")
        worker.moveToThread(thread)
        thread.started.connect(worker.run)
        thread.start()

    def cancel(self) -> None:
        """Stop after the step in progress (``cancelled`` follows)."""
        if self._worker is not None:
            self._worker.stop = True

    def wait(self, timeout_ms: int = 60_000) -> bool:
        """Wait for the worker thread to end (the signals still need the event loop)."""
        return self._thread.wait(timeout_ms) if self._thread is not None else True

    def close(self) -> None:
        self.cancel()
        if self._thread is not None:
            self._thread.quit()
            self._thread.wait()

    def _done(self, *_args) -> None:
        self._worker = None
        if self._thread is not None:
            self._thread.quit()
            self._thread.wait()
            self._thread.deleteLater()
            self._thread = None


# --- the charts -------------------------------------------------------------------------


class ClassBarChart(pg.PlotWidget):
    """Horizontal bars, one row per class (generated, with the real reference beside it);
    ``class_clicked(name)`` when a row is clicked."""

    class_clicked = Signal(str)

    def __init__(self, title: str, parent: QWidget | None = None) -> None:
        super().__init__(parent, background="w")
        self.setMenuEnabled(False)
        self.setMouseEnabled(x=False, y=False)
        self.hideButtons()
        self.setTitle(
            f"{title} &nbsp; <span style='color:{GENERATED_COLOUR}'>■ generated</span> "
            f"<span style='color:{REAL_COLOUR}'>■ real</span>",
            color="#202020",
        )
        self.class_names: tuple[str, ...] = ()
        self.generated: np.ndarray = np.zeros(0)
        self.real: np.ndarray = np.zeros(0)
        self._bars: list[pg.BarGraphItem] = []
        self.scene().sigMouseClicked.connect(self._on_click)

    def set_values(
        self, class_names, generated: list[float | None], real: list[float | None]
    ) -> None:
        """Values per class (None: not measured, drawn as 0)."""
        for item in self._bars:
            self.removeItem(item)
        self.class_names = tuple(class_names)
        self.generated = np.array([np.nan if v is None else v for v in generated], float)
        self.real = np.array([np.nan if v is None else v for v in real], float)
        rows = np.arange(len(self.class_names))
        self._bars = [
            pg.BarGraphItem(x0=0, y=rows - 0.18, height=0.34, width=np.nan_to_num(self.generated),
                            brush=GENERATED_COLOUR, pen=None),
            pg.BarGraphItem(x0=0, y=rows + 0.18, height=0.34, width=np.nan_to_num(self.real),
                            brush=REAL_COLOUR, pen=None),
        ]  # fmt: skip
        for item in self._bars:
            self.addItem(item)
        axis = self.getAxis("left")
        axis.setTicks([list(enumerate(self.class_names))])
        self.getViewBox().invertY(True)  # the first class on top, as in the tables
        top = np.nanmax(np.concatenate([self.generated, self.real, [0.0]]))
        self.setXRange(0, float(top) * 1.05 if top > 0 else 1.0, padding=0)
        self.setYRange(-0.6, len(self.class_names) - 0.4, padding=0)

    def row_centre(self, index: int) -> tuple[float, float]:
        """The view coordinates of class ``index``'s row, halfway along the axis (tests)."""
        x_range = self.getViewBox().viewRange()[0]
        return (x_range[0] + x_range[1]) / 2, float(index)

    def _on_click(self, event) -> None:
        box = self.getViewBox()
        if not box.sceneBoundingRect().contains(event.scenePos()):
            return
        row = int(round(box.mapSceneToView(event.scenePos()).y()))
        if 0 <= row < len(self.class_names):
            self.class_clicked.emit(self.class_names[row])


# --- the panel --------------------------------------------------------------------------


class ResultsPanel(QWidget):
    """The Results tab over the lab's `AppState` (whose model it evaluates, and whose
    action a class click sets).

    Args:
        state: the lab's state.
        report_error: failures (an evaluation that cannot run, a report that does not fit).
        ask_report_path: a report file chosen by the user (default: a `QFileDialog`); the
            attributes ``ask_cache_folder`` and ``ask_recognizer_path`` (same kind) pick the
            real data and the recogniser.
        make_inputs: what a model is evaluated against (default: `default_inputs`).
        threaded: evaluate on a worker thread (False: on the GUI thread, for tests).
    """

    def __init__(
        self,
        state: AppState,
        report_error: ErrorReporter,
        ask_report_path: Callable[[], str | None] | None = None,
        make_inputs: InputsFactory | None = None,
        *,
        threaded: bool = True,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.state = state
        self.report_error = report_error
        self.ask_report_path = ask_report_path or self._ask_report_path
        self.ask_cache_folder = self._ask_cache_folder
        self.ask_recognizer_path = self._ask_recognizer_path
        self.make_inputs = make_inputs or default_inputs
        self.report: dict | None = None  # the report on screen
        self.runner = EvaluationRunner(threaded, self)
        self.runner.progress.connect(self._on_progress)
        self.runner.finished.connect(self._on_finished)
        self.runner.failed.connect(self._on_failed)
        self.runner.cancelled.connect(self._on_cancelled)

        row = QHBoxLayout(self)
        row.addWidget(self._build_controls())
        charts = QVBoxLayout()
        self.accuracy_chart = ClassBarChart("Accuracy per class (%)", self)
        self.fid_chart = ClassBarChart("FID_m per class (FID of each class)", self)
        for chart in (self.accuracy_chart, self.fid_chart):
            chart.class_clicked.connect(self.choose_class)
            charts.addWidget(chart, stretch=1)
        row.addLayout(charts, stretch=1)
        state.model_changed.connect(self._show_model)
        self._show_model()
        self._show_report(None)

    # --- building -----------------------------------------------------------------------

    def _build_controls(self) -> QWidget:
        column = QWidget(self)
        column.setFixedWidth(460)
        layout = QVBoxLayout(column)
        box = QGroupBox("Evaluate the loaded model", column)
        form = QFormLayout(box)
        self.model_label = QLabel(box)
        self.model_label.setWordWrap(True)
        self.per_class_spin = QSpinBox(box)
        self.per_class_spin.setRange(2, 1000)
        self.per_class_spin.setValue(DEFAULT_PER_CLASS)
        self.per_class_spin.setToolTip("Generated samples per class (the protocol uses 100)")
        self.repeats_spin = QSpinBox(box)
        self.repeats_spin.setRange(1, 100)
        self.repeats_spin.setValue(DEFAULT_REPEATS)
        self.repeats_spin.setToolTip("Draws for the Diversity and Multimodality intervals")
        self.real_clips_spin = QSpinBox(box)
        self.real_clips_spin.setRange(4, SYNTHETIC_CLIPS_PER_ACTION)
        self.real_clips_spin.setValue(DEFAULT_REAL_CLIPS)
        self.real_clips_spin.setToolTip(
            "Clips per action of the synthetic held-out and training sets (the protocol uses "
            f"{SYNTHETIC_CLIPS_PER_ACTION}; fewer is faster)"
        )
        self.data_box = QComboBox(box)
        self.data_box.addItem("Synthetic (held-out seed 1)", "synthetic")
        self.data_box.addItem(OPEN_ITEM, None)
        self.data_box.setToolTip(
            "Real data: the synthetic held-out set, or a cache of 'main.py prepare' (its test "
            "split is the real reference, its train split the nearest-clip check)"
        )
        self.data_box.activated.connect(lambda i: self._choose(self.data_box, i))
        self.recognizer_box = QComboBox(box)
        self.recognizer_box.addItem("Default (resources/)", "default")
        self.recognizer_box.addItem(OPEN_ITEM, None)
        self.recognizer_box.setToolTip("The recogniser whose features and labels score it")
        self.recognizer_box.activated.connect(lambda i: self._choose(self.recognizer_box, i))
        self._chosen = {self.data_box: 0, self.recognizer_box: 0}
        self.evaluate_button = QPushButton("Evaluate", box)
        self.evaluate_button.clicked.connect(self.evaluate)
        self.cancel_button = QPushButton("Cancel", box)
        self.cancel_button.clicked.connect(self.runner.cancel)
        self.open_button = QPushButton("Open report…", box)
        self.open_button.setToolTip("A report written by 'main.py evaluate --out FILE'")
        self.open_button.clicked.connect(self._on_open)
        buttons = QHBoxLayout()
        for button in (self.evaluate_button, self.cancel_button, self.open_button):
            buttons.addWidget(button)
        self.progress_bar = QProgressBar(box)
        self.progress_bar.setTextVisible(True)
        self.status_label = QLabel(box)
        self.status_label.setWordWrap(True)
        form.addRow(self.model_label)
        form.addRow("Samples per class", self.per_class_spin)
        form.addRow("Repeats", self.repeats_spin)
        form.addRow("Real clips per action", self.real_clips_spin)
        form.addRow("Real data", self.data_box)
        form.addRow("Recogniser", self.recognizer_box)
        form.addRow(buttons)
        form.addRow(self.progress_bar)
        form.addRow(self.status_label)
        layout.addWidget(box)

        results = QGroupBox("Results", column)
        results_layout = QVBoxLayout(results)
        self.header_label = QLabel(results)
        self.header_label.setWordWrap(True)
        self.table = QTableWidget(len(METRIC_ROWS), 2, results)
        self.table.setHorizontalHeaderLabels(["Generated", "Real (reference)"])
        self.table.setVerticalHeaderLabels([title for title, _, _ in METRIC_ROWS])
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.table.verticalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.memorisation_label = QLabel(results)
        self.memorisation_label.setWordWrap(True)
        self.separation_label = QLabel(results)
        self.separation_label.setWordWrap(True)
        self.confusion_label = QLabel(results)
        self.confusion_label.setWordWrap(True)
        self.notes_label = QLabel(results)
        self.notes_label.setWordWrap(True)
        self.notes_label.setStyleSheet("color: #606060")
        for widget in (
            self.header_label, self.table, self.memorisation_label, self.separation_label,
            self.confusion_label, self.notes_label,
        ):  # fmt: skip
            results_layout.addWidget(widget)
        results_layout.addStretch(1)
        layout.addWidget(results, stretch=1)
        return column

    # --- evaluating ---------------------------------------------------------------------

    @property
    def settings(self) -> EvaluationSettings:
        return EvaluationSettings(
            self.per_class_spin.value(), self.repeats_spin.value(),
            real_clips=self.real_clips_spin.value(), data=self.data_box.currentData(),
            recognizer=self.recognizer_box.currentData(),
        )  # fmt: skip

    def _choose(self, box: QComboBox, index: int) -> None:
        """``box``'s item ``index`` was picked: "Open…" asks for a path (added as an item
        and selected; cancelled: the previous choice comes back)."""
        if box.itemData(index) is None:
            ask = self.ask_cache_folder if box is self.data_box else self.ask_recognizer_path
            path = ask()
            if not path:
                box.setCurrentIndex(self._chosen[box])
                return
            index = box.findData(str(path))
            if index < 0:
                index = box.count() - 1
                box.insertItem(index, Path(path).name, str(path))
                box.setItemData(index, str(path), Qt.ItemDataRole.ToolTipRole)
            box.setCurrentIndex(index)
        self._chosen[box] = index
        self.real_clips_spin.setEnabled(self.data_box.currentData() == "synthetic")

    def evaluate(self) -> bool:
        """Evaluate the lab's model (on the worker); returns whether it started. The report
        replaces the one on screen when it is done."""
        sampler, source = self.state.sampler, self.state.model_source
        if sampler is None or self.runner.running:
            return False
        settings, make_inputs = self.settings, self.make_inputs

        def job(on_progress) -> dict:
            inputs = make_inputs(sampler, settings)
            result = run_evaluation(sampler, inputs, settings, on_progress)
            result["generator"] = source or result["generator"]
            return result

        self._show_running(True)
        self.status_label.setText(f"evaluating {display_name(source)}…")
        self.runner.start(job)
        return True

    def _on_progress(self, stage: str, done: int, total: int) -> None:
        self.progress_bar.setRange(0, max(total, 1))
        self.progress_bar.setValue(done)
        self.progress_bar.setFormat(f"{STAGES.get(stage, stage)}: %v / %m")

    def _on_finished(self, report: dict) -> None:
        self._show_report(report)
        self._show_running(False)
        self.status_label.setText("done")

    def _on_failed(self, message: str) -> None:
        self._show_running(False)
        self.status_label.setText("the evaluation failed")
        self.report_error("Cannot evaluate the model", message)

    def _on_cancelled(self) -> None:
        self._show_running(False)
        self.status_label.setText("cancelled")

    def _show_running(self, running: bool) -> None:
        self.evaluate_button.setEnabled(not running and self.state.sampler is not None)
        self.cancel_button.setEnabled(running)
        self.open_button.setEnabled(not running)
        if running:
            self.progress_bar.setRange(0, 0)  # busy until the first step reports
        else:
            self.progress_bar.setRange(0, 1)
            self.progress_bar.setValue(1 if self.report is not None else 0)
            self.progress_bar.setFormat("")

    def close_runner(self) -> None:
        """Stop an evaluation in progress and wait for its thread (the window closes)."""
        self.runner.close()

    # --- reports ------------------------------------------------------------------------

    def open_report(self, path: str | Path) -> bool:
        """Show the report at ``path``; one that cannot be read or is of another model is
        reported (one line) and the view keeps what it showed."""
        try:
            report = read_report(path)
            sampler = self.state.sampler
            mismatch = None if sampler is None else report_mismatch(report, sampler)
            if mismatch is not None:
                raise ReportError(
                    f"{path}: the report is of another model than "
                    f"{display_name(self.state.model_source)} ({mismatch})"
                )
        except ReportError as exc:
            self.report_error("Cannot open the report", str(exc))
            return False
        self._show_report(report)
        self.status_label.setText(f"opened {Path(path).name}")
        return True

    def _on_open(self) -> None:
        path = self.ask_report_path()
        if path:
            self.open_report(path)

    def _ask_cache_folder(self) -> str | None:
        return QFileDialog.getExistingDirectory(self, "Real data: a prepared cache folder") or None

    def _ask_recognizer_path(self) -> str | None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open a recogniser", "", "Recognisers (*.safetensors);;All files (*)"
        )
        return path or None

    def _ask_report_path(self) -> str | None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open an evaluation report", "", "Evaluation reports (*.json);;All files (*)"
        )
        return path or None

    # --- classes ------------------------------------------------------------------------

    def choose_class(self, name: str) -> None:
        """Make ``name`` the lab's action (when the loaded model has it)."""
        sampler = self.state.sampler
        if sampler is not None and name in sampler.class_names:
            self.state.set_action(name)

    # --- state → view -------------------------------------------------------------------

    def _show_model(self, *_args) -> None:
        sampler = self.state.sampler
        if sampler is None:
            self.model_label.setText("No model loaded.")
        else:
            self.model_label.setText(
                f"Model: {display_name(self.state.model_source)} ({sampler.persons} "
                f"person{'s' if sampler.persons != 1 else ''}, "
                f"{len(sampler.class_names)} classes)"
            )
        self._show_running(self.runner.running)

    def _fit_table(self) -> None:
        """Exactly as tall as its rows: no empty space, no scrolling."""
        self.table.resizeRowsToContents()
        height = self.table.horizontalHeader().height() + self.table.verticalHeader().length()
        self.table.setFixedHeight(height + 2 * self.table.frameWidth())

    def cell(self, row: str, column: int) -> str:
        """The text of the table cell of metric ``row`` (a key, e.g. ``"fid_w"``) in column
        0 (generated) or 1 (real)."""
        index = [key for _, key, _ in METRIC_ROWS].index(row)
        item = self.table.item(index, column)
        return item.text() if item is not None else ""

    def _show_report(self, report: dict | None) -> None:
        self.report = report
        for r, (_, key, style) in enumerate(METRIC_ROWS):
            for c, part in enumerate(("generated", "real")):
                value = None if report is None else report[part].get(key)
                self.table.setItem(r, c, QTableWidgetItem(format_metric(value, style)))
        self._fit_table()
        if report is None:
            self.header_label.setText("No results yet: Evaluate, or open a report.")
            self.memorisation_label.setText("")
            self.separation_label.setText("")
            self.confusion_label.setText("")
            self.notes_label.setText("")
            for chart in (self.accuracy_chart, self.fid_chart):
                chart.set_values((), [], [])
            return
        sizes = report.get("sizes", {})
        self.header_label.setText(
            f"{display_name(str(report.get('generator', '?')))} on {report['dataset']}: "
            f"{report.get('per_class', '?')} samples per class, {report.get('frames', '?')} "
            f"frames, seed {report.get('seed', 0)}; "
            f"{sizes.get('real_samples', 0) + sizes.get('real_statistics', 0)} real windows; "
            f"recogniser {Path(str(report.get('recognizer', '?'))).name}"
        )
        memo = report.get("memorisation")
        self.memorisation_label.setText(
            "Nearest training clip (mean per-joint error after aligning root and heading): "
            f"generated median {memo['generated_median_m']:.3f} m, real "
            f"{memo['real_median_m']:.3f} m; ratio {format_metric(memo['ratio'], 'number')} "
            "(near 0: copies training clips)"
            if memo
            else "Nearest training clip: not measured"
        )
        apart = report.get("separation")  # absent for one person and in older reports
        self.separation_label.setText(
            "Closest pair of persons (mean per-joint distance): generated median "
            f"{apart['generated_median_m']:.3f} m, real {apart['real_median_m']:.3f} m; ratio "
            f"{format_metric(apart['ratio'], 'number')} (near 0: persons on top of each other)"
            if apart
            else ""
        )
        self.confusion_label.setText(confusion_summary(report))
        self.notes_label.setText("\n".join(f"Note: {n}" for n in report.get("notes", [])))
        names = list(report["class_names"])
        per_class = {part: report[part]["per_class"] for part in ("generated", "real")}

        def values(part: str, key: str, scale: float = 1.0) -> list[float | None]:
            out = []
            for name in names:
                value = per_class[part].get(name, {}).get(key)
                out.append(None if value is None else scale * value)
            return out

        self.accuracy_chart.set_values(
            names, values("generated", "accuracy", 100), values("real", "accuracy", 100)
        )
        self.fid_chart.set_values(names, values("generated", "fid"), values("real", "fid"))


def confusion_summary(report: dict, min_share: float = CONFUSION_SHARE) -> str:
    """The classes whose generated samples the recogniser took for one other class at least
    ``min_share`` of the time, most taken first ("" for reports without the counts)."""
    per_class = report["generated"]["per_class"]
    if not any("predicted" in entry for entry in per_class.values()):
        return ""
    listed = []  # (class, the class it was taken for, share)
    for name in report["class_names"]:
        taken = most_taken_for(name, per_class[name])
        if taken is not None and taken[1] >= min_share:
            listed.append((name, *taken))
    if not listed:
        return f"Generated samples taken for another class: none as often as {min_share:.0%}"
    listed.sort(key=lambda row: -row[2])  # stable: classes taken equally often keep their order
    return "Generated samples most often taken for another class: " + ", ".join(
        f"{name} → {other} {share:.0%}" for name, other, share in listed
    )


def format_metric(value, style: str) -> str:
    """A report value as the table shows it (``–`` when not measured)."""
    if value is None:
        return "–"
    if style == "percent":
        return f"{100 * value:.1f}"
    if style == "interval":
        return f"{value['mean']:.3f} ± {value['half_width']:.3f}"
    return f"{value:.3f}"
