"""The comparison tab: a real clip next to a generated one, model A next to model B, or a
generated sample next to its nearest training clip.

`ComparePanel` holds the controls (mode, action, clip index of the data set, seed, the two
models), a `CompareView` and a `PlaybackBar`. It has its own `AppState` and
`PlaybackClock`: the state's clip carries both motions (``clip.samples``, left and right)
and one frame counter, so the two sides always show the same moment (a shorter side holds
its last pose). The view is one `QtInteractor` with two renderers whose fixed-preset
cameras are linked (`viewers.side_by_side.SideBySideScene`).

The pair is made on a `ClipGenerator` worker, as the Generate tab's clips are: the controls
become a job on the GUI thread (a `core.sampling.SampleRequest` per model, checked there),
the worker serves it (`MotionSampler.serve`), and out-of-date pairs are dropped.

Real clips come from the embedded synthetic data set by default, exactly as training sees
it: clip ``index`` of action ``a`` is `core.data.synthetic.synthetic_clip` (the data set's
own function for that clip). A prepared cache folder (``main.py prepare``;
``DIR`` or ``DIR:SPLIT``) can be opened instead: its clips are browsed by action
(`core.data.cache.load_cache_motions`), clip ``index`` being the index-th clip of the action
in the split. Both sides are centred on the ground for the shared camera, which frames
both alike (`viewers.side_by_side.SideBySideScene`).

Models of every kind (ActFormer and the baselines) are compared alike. Model B lists only
the models that can be compared with model A (same persons, same actions); the others are
listed disabled, their tooltip saying why, and a choice that cannot be used (a file that
does not load or does not fit) is refused: the box shows the previous model again and the
view keeps the previous pair.

The "Nearest training clip" mode puts model A's sample beside the training clip of
the same action that is nearest to it (`core.memorisation.nearest_training_clip`: mean
per-joint position error in metres after aligning root position and heading), searched
in the data set of the real side; the clip is shown so aligned, in the sample's frame.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from enum import StrEnum

import numpy as np
from PySide6.QtCore import QSignalBlocker, Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from app.errors import ErrorReporter
from app.generation import ClipGenerator, Job
from app.models import (
    ModelLoadError,
    ModelSummary,
    default_persons,
    default_source,
    display_name,
    incompatibility,
    load_model,
    model_summary,
)
from app.panels.playback import PlaybackBar
from app.playback import PlaybackClock
from app.settings import LabSettings
from app.state import MAX_SEED, AppState, Clip
from core.data.cache import load_cache_motions, read_manifest, resolve_cache_spec
from core.data.dataset import SYNTHETIC_CLIPS_PER_ACTION
from core.data.synthetic import synthetic_clip
from core.memorisation import (
    NearestClip,
    canonical,
    canonical_transform,
    nearest_training_clip,
)
from core.motion import Motion
from core.sampling import MotionSampler, SampleRequest, available_default_persons
from viewers.side_by_side import SideBySideScene, centred

os.environ.setdefault("QT_API", "pyside6")
from pyvistaqt import QtInteractor  # noqa: E402

OPEN_ITEM = "__open__"
SYNTHETIC = "synthetic"
DATA_SEED = 0  # the seed of the default data set (`load_dataset("synthetic", P)`)
CONTROLS_WIDTH = 320  # the controls column (px)
TITLE_FONT_PX = 14  # the titles' size where they fit (`_same_length`)
MODEL_TIPS = {
    "a": "The model whose samples are compared (Open… loads a model file of any kind)",
    "b": "Models with model A's persons and actions; the others are greyed out, their "
    "tooltip says why",
}


class CompareMode(StrEnum):
    REAL = "real"  # a data set clip | model A's sample
    MODELS = "models"  # model A's sample | model B's sample
    NEAREST = "nearest"  # model A's sample | the nearest training clip of its action


MODE_NAMES = {
    CompareMode.REAL: "Real vs generated",
    CompareMode.MODELS: "Model A vs model B",
    CompareMode.NEAREST: "Nearest training clip",
}


def real_clip(action: str, persons: int, index: int, seed: int = DATA_SEED) -> Motion:
    """Clip ``index`` of ``action`` in the synthetic data set for ``persons`` persons."""
    if not 0 <= index < SYNTHETIC_CLIPS_PER_ACTION:
        raise ValueError(f"clip index must be 0..{SYNTHETIC_CLIPS_PER_ACTION - 1}, got {index}")
    return synthetic_clip(action, persons, index, seed)


class CacheClips:
    """The clips of one prepared cache split, by action (``by_action[a]``: its Motions in
    cache order)."""

    def __init__(self, spec: str) -> None:
        """Raises `core.data.cache.CacheError` (a ValueError) for anything but a cache."""
        resolved = resolve_cache_spec(spec)
        if resolved is None:
            raise ValueError(f"{spec}: no such folder")
        folder, split = resolved
        manifest = read_manifest(folder)
        motions = load_cache_motions(folder, split)
        self.spec = spec
        self.name = str(manifest.get("name") or folder.name)
        self.split = motions[0].metadata["split"] if motions else (split or "")
        self.persons = int(manifest["persons"])
        self.by_action: dict[str, list[Motion]] = {}
        for motion in motions:
            self.by_action.setdefault(motion.action, []).append(motion)
        if not self.by_action:
            raise ValueError(f"{spec}: the cache split {self.split!r} holds no clips")

    @property
    def actions(self) -> list[str]:
        return sorted(self.by_action)

    def clip(self, action: str, index: int) -> Motion:
        clips = self.by_action.get(action)
        if not clips:
            raise ValueError(
                f"the data set {self.name} has no clips of {action!r}; "
                f"it has: {', '.join(self.actions)}"
            )
        if not 0 <= index < len(clips):
            raise ValueError(f"clip index must be 0..{len(clips) - 1}, got {index}")
        return clips[index]


class CompareView(QWidget):
    """Two renderers in one `QtInteractor`, drawing ``state.clip.samples`` side by side at
    ``state.frame``. ``drawn`` is emitted after a new pair was rendered."""

    drawn = Signal()

    def __init__(self, state: AppState, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.state = state
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.plotter = QtInteractor(
            self, shape=(1, 2), auto_update=False, border=True, border_color="#D0D0D0"
        )
        layout.addWidget(self.plotter)
        self.scene: SideBySideScene | None = None
        self.camera_preset = "front"
        self.trails = False
        self.ghost = False
        state.clip_changed.connect(self.show_clip)
        state.frame_changed.connect(self.show_frame)

    def show_clip(self, clip: Clip) -> None:
        titles = _same_length(clip.metadata.get("titles", ("", "")))
        frame = min(self.state.frame, clip.num_frames - 1)
        if self.scene is None:
            self.scene = SideBySideScene(
                self.plotter, clip.samples, titles=titles, camera=self.camera_preset
            )
            for actor in self.scene.title_actors:  # the same size on both sides
                actor.SetMaximumFontSize(TITLE_FONT_PX)
                actor.GetTextProperty().SetFontFamilyToCourier()  # see `_same_length`
            for scene in self.scene.scenes:
                scene.set_trails(self.trails, render=False)
                scene.set_ghost(self.ghost, render=False)
            self.scene.set_frame(frame, render=self.isVisible())
        else:
            self.scene.set_motions(clip.samples, titles=titles, render=False)
            self.scene.set_frame(frame, render=self.isVisible())
        self.drawn.emit()

    def show_frame(self, frame: int) -> None:
        if self.scene is not None and frame < self.scene.num_frames:
            self.scene.set_frame(frame, render=self.isVisible())

    def set_camera(self, preset: str) -> None:
        self.camera_preset = preset
        if self.scene is not None:
            self.scene.set_camera(preset, render=self.isVisible())

    def set_trails(self, enabled: bool) -> None:
        self.trails = bool(enabled)
        self._apply(lambda scene: scene.set_trails(self.trails, render=False))

    def set_ghost(self, enabled: bool) -> None:
        self.ghost = bool(enabled)
        self._apply(lambda scene: scene.set_ghost(self.ghost, render=False))

    def _apply(self, change) -> None:
        if self.scene is not None:
            for scene in self.scene.scenes:
                change(scene)
            if self.isVisible():
                self.plotter.render()

    def close_plotter(self) -> None:
        self.plotter.close()


class ComparePanel(QWidget):
    """Controls + side-by-side view + playback bar of the comparison tab.

    Args:
        main_state: the lab's state; model A is its model (until another is chosen for A),
            the action starts as its action.
        settings: recent model files (offered as model choices).
        report_error: failures (a model that does not load, an action a model lacks).
        ask_model_path: a model file chosen by the user (default: a `QFileDialog`).
        ask_dataset_folder: a prepared cache folder chosen by the user (default: a
            `QFileDialog`); the real side browses it instead of the synthetic data set.
        manual_clock: playback only through ``clock.advance(ms)`` (tests).
        threaded: make the pairs on a worker thread (False: on the GUI thread, for tests).
    """

    def __init__(
        self,
        main_state: AppState,
        settings: LabSettings,
        report_error: ErrorReporter,
        ask_model_path: Callable[[], str | None] | None = None,
        ask_dataset_folder: Callable[[], str | None] | None = None,
        *,
        manual_clock: bool = False,
        threaded: bool = True,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.main_state = main_state
        self.settings = settings
        self.report_error = report_error
        self.ask_model_path = ask_model_path or self._ask_model_path
        self.ask_dataset_folder = ask_dataset_folder or self._ask_dataset_folder
        self.dataset: CacheClips | None = None  # None: the synthetic data set
        self._training_clips: dict[tuple[str, str, int], list[Motion]] = {}  # (data, action, P)
        self._built = False
        self.state = AppState(self)
        self.clock = PlaybackClock(self.state, self, manual=manual_clock)
        self._samplers: dict[str, MotionSampler] = {}
        if main_state.sampler is not None:
            self._samplers[main_state.model_source] = main_state.sampler
        self.sources = {"a": main_state.model_source or default_source(1), "b": ""}
        self.sources["b"] = self.sources["a"]
        self.follow_main_model = True  # model A is the lab's model until chosen here
        main_state.model_changed.connect(self._on_main_model)

        self.generator = ClipGenerator(
            self.state, threaded=threaded, make_job=self._job, parent=self
        )
        self.generator.failed.connect(lambda reason: self.report_error("Cannot compare", reason))
        self.generator.generated.connect(self._on_generated)

        column = QVBoxLayout(self)
        column.setContentsMargins(0, 0, 0, 0)
        row = QHBoxLayout()
        row.addWidget(self._build_controls())
        self.view = CompareView(self.state, self)
        row.addWidget(self.view, stretch=1)
        self.playback_bar = PlaybackBar(self.state, self)
        self.playback_bar.camera_chosen.connect(self.view.set_camera)
        column.addLayout(row, stretch=1)
        column.addWidget(self.playback_bar)
        self._show_models()
        self._show_datasets()
        self._built = True
        self._show_actions()

    # --- building -----------------------------------------------------------------------

    def _build_controls(self) -> QWidget:
        column = QWidget(self)
        column.setFixedWidth(CONTROLS_WIDTH)
        layout = QVBoxLayout(column)
        box = QGroupBox("Compare", column)
        form = self.controls_form = QFormLayout(box)
        # The fields take the room the labels leave (long model names are elided by the
        # combo boxes, never the labels); rows wrap when even that is too narrow.
        form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        form.setRowWrapPolicy(QFormLayout.RowWrapPolicy.WrapLongRows)
        self.mode_box = _compact_combo(box)
        for mode, name in MODE_NAMES.items():
            self.mode_box.addItem(name, mode.value)
        self.mode_box.currentIndexChanged.connect(self._on_mode)
        self.model_a_box = _compact_combo(box)
        self.model_a_box.activated.connect(lambda i: self._on_model_chosen("a", i))
        self.model_b_box = _compact_combo(box)
        self.model_b_box.activated.connect(lambda i: self._on_model_chosen("b", i))
        self.seed_spin = QSpinBox(box)
        self.seed_spin.setRange(0, MAX_SEED)
        self.seed_spin.setToolTip("The latent seed of the generated side(s)")
        self.seed_spin.valueChanged.connect(self.schedule)
        self.labels: dict[str, QLabel] = {}
        for name, field in (("Mode", self.mode_box), ("Model A", self.model_a_box),
                            ("Model B", self.model_b_box), ("Seed", self.seed_spin)):  # fmt: skip
            label = self.labels[name] = QLabel(name, box)
            label.setBuddy(field)
            form.addRow(label, field)
        layout.addWidget(box)

        data = self.data_box = QGroupBox("Data set (synthetic)", column)
        data_form = QVBoxLayout(data)
        self.dataset_box = QComboBox(data)
        self.dataset_box.setToolTip("The real clips: the synthetic data set or a prepared cache")
        self.dataset_box.activated.connect(self._on_dataset_chosen)
        data_form.addWidget(self.dataset_box)
        self.action_list = QListWidget(data)
        self.action_list.currentTextChanged.connect(self._on_action)
        self.clip_spin = QSpinBox(data)
        self.clip_spin.setRange(0, SYNTHETIC_CLIPS_PER_ACTION - 1)
        self.clip_spin.setToolTip("Which real clip of the action (the data set's clip index)")
        self.clip_spin.valueChanged.connect(self.schedule)
        clip_row = QHBoxLayout()
        clip_row.addWidget(QLabel("Clip", data))
        clip_row.addWidget(self.clip_spin, stretch=1)
        data_form.addWidget(self.action_list, stretch=1)
        data_form.addLayout(clip_row)
        layout.addWidget(data, stretch=1)
        self.info_label = QLabel(column)
        self.info_label.setWordWrap(True)
        layout.addWidget(self.info_label)
        self._on_mode()
        return column

    # --- controls -----------------------------------------------------------------------

    @property
    def mode(self) -> CompareMode:
        return CompareMode(self.mode_box.currentData())

    def set_mode(self, mode: CompareMode | str) -> None:
        self.mode_box.setCurrentIndex(self.mode_box.findData(CompareMode(mode).value))

    def set_action(self, action: str) -> None:
        matches = self.action_list.findItems(action, Qt.MatchFlag.MatchExactly)
        if not matches:
            raise ValueError(f"no action {action!r} to compare")
        self.action_list.setCurrentItem(matches[0])

    @property
    def action(self) -> str:
        item = self.action_list.currentItem()
        return item.text() if item is not None else ""

    def _on_mode(self, *_args) -> None:
        mode = self.mode
        self.clip_spin.setEnabled(mode == CompareMode.REAL)
        self.dataset_box.setEnabled(mode != CompareMode.MODELS)
        self.model_b_box.setEnabled(mode == CompareMode.MODELS)
        if self._built:
            self._show_actions()
        self.schedule()

    def sampler(self, side: str) -> MotionSampler:
        """The loaded model of side ``"a"`` or ``"b"``; raises `ModelLoadError`."""
        source = self.sources[side]
        if source not in self._samplers:
            self._samplers[source] = load_model(source)
        return self._samplers[source]

    def set_model(self, side: str, source: str) -> bool:
        """Use model ``source`` on side ``side``. A model that does not load, or a model B
        that cannot be compared with model A (`app.models.incompatibility`), is reported and
        refused: the previous model stays, in the box and in the view. A new model A that
        model B does not fit makes model B model A."""
        try:
            sampler = self._samplers.get(source) or load_model(source)
        except ModelLoadError as exc:
            self.report_error("Could not load the model", str(exc))
            self._show_models()
            return False
        if side == "b":
            reason = incompatibility(ModelSummary.of(sampler), self.summary("a"))
            if reason is not None:
                self.report_error(
                    "Model B cannot be compared with model A",
                    f"{display_name(source)}: {reason} ({display_name(self.sources['a'])})",
                )
                self._show_models()
                return False
        self._samplers[source] = sampler
        if default_persons(source) is None:
            self.settings.add_recent_model(source)
        self._use(side, source)
        return True

    def _use(self, side: str, source: str) -> None:
        self.sources[side] = source
        if side == "a" and self.summary("b", quiet=True) is not None:
            if incompatibility(self.summary("b"), self.summary("a")) is not None:
                self.sources["b"] = source  # B must fit A: the same model always does
        self._show_models()
        if side == "a":
            self._show_actions()
        self.schedule()

    def summary(self, side: str, *, quiet: bool = False) -> ModelSummary | None:
        """What side ``side``'s model is (persons, actions); raises `ModelLoadError` (None
        with ``quiet``)."""
        try:
            return self._summary_of(self.sources[side])
        except ModelLoadError:
            if quiet:
                return None
            raise

    def _summary_of(self, source: str) -> ModelSummary:
        sampler = self._samplers.get(source)
        return ModelSummary.of(sampler) if sampler is not None else model_summary(source)

    def _on_main_model(self, sampler: MotionSampler) -> None:
        if not self.follow_main_model:
            return
        source = self.main_state.model_source
        self._samplers[source] = sampler
        self._use("a", source)

    def _on_model_chosen(self, side: str, index: int) -> None:
        box = self.model_a_box if side == "a" else self.model_b_box
        source = box.itemData(index)
        if side == "a":
            self.follow_main_model = False
        if source == OPEN_ITEM:
            path = self.ask_model_path()
            if path:
                self.set_model(side, path)
            else:
                self._show_models()
        elif source and source != self.sources[side]:
            self.set_model(side, source)

    def _ask_model_path(self) -> str | None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open a model", "", "Generator models (*.safetensors);;All files (*)"
        )
        return path or None

    @property
    def model_sources(self) -> list[str]:
        """The models offered on both sides: the default models, the two in use, the
        recent model files (of any kind)."""
        sources = [default_source(p) for p in available_default_persons()]
        for source in (*self.sources.values(), *self.settings.recent_models):
            if source and source not in sources:
                sources.append(source)
        return sources

    def why_not_b(self, source: str) -> str | None:
        """Why ``source`` cannot be model B (None: it can)."""
        try:
            return incompatibility(self._summary_of(source), self.summary("a"))
        except ModelLoadError as exc:
            return str(exc)

    def _show_models(self) -> None:
        sources = self.model_sources
        for side, box in (("a", self.model_a_box), ("b", self.model_b_box)):
            with QSignalBlocker(box):
                box.clear()
                for source in sources:
                    box.addItem(display_name(source), source)
                    tip = source
                    if side == "b" and (reason := self.why_not_b(source)) is not None:
                        tip = f"{source}\ncannot be compared with model A: {reason}"
                        box.model().item(box.count() - 1).setEnabled(False)
                    box.setItemData(box.count() - 1, tip, Qt.ItemDataRole.ToolTipRole)
                box.insertSeparator(box.count())
                box.addItem("Open…", OPEN_ITEM)
                box.setCurrentIndex(max(box.findData(self.sources[side]), 0))
                box.setToolTip(f"{display_name(self.sources[side])}\n{MODEL_TIPS[side]}")

    # --- the data set -------------------------------------------------------------------

    def set_dataset(self, spec: str) -> bool:
        """Browse ``spec`` (``"synthetic"``, a cache ``DIR`` or ``DIR:SPLIT``) on the real
        side; a failure is reported and the current data set stays."""
        if spec == SYNTHETIC:
            self.dataset = None
        else:
            try:
                dataset = CacheClips(spec)
                persons = self.sampler("a").persons
            except (ValueError, OSError, ModelLoadError) as exc:
                self.report_error("Could not open the data set", str(exc))
                self._show_datasets()
                return False
            if dataset.persons != persons:
                self.report_error(
                    "Could not open the data set",
                    f"{spec}: the cache holds {dataset.persons}-person clips, model A makes "
                    f"{persons}-person motions",
                )
                self._show_datasets()
                return False
            self.dataset = dataset
            self.settings.dataset_folder = spec
        self._show_datasets()
        self._show_actions()
        self.schedule()
        return True

    def _on_dataset_chosen(self, index: int) -> None:
        spec = self.dataset_box.itemData(index)
        if spec == OPEN_ITEM:
            folder = self.ask_dataset_folder()
            if folder:
                self.set_dataset(folder)
            else:
                self._show_datasets()
        elif spec and spec != self.dataset_spec:
            self.set_dataset(spec)

    @property
    def dataset_spec(self) -> str:
        return self.dataset.spec if self.dataset is not None else SYNTHETIC

    def _ask_dataset_folder(self) -> str | None:
        folder = QFileDialog.getExistingDirectory(
            self, "Open a prepared data set cache", self.settings.dataset_folder
        )
        return folder or None

    def _show_datasets(self) -> None:
        specs = [SYNTHETIC]
        for spec in (self.dataset_spec, self.settings.dataset_folder):
            if spec and spec not in specs:
                specs.append(spec)
        with QSignalBlocker(self.dataset_box):
            self.dataset_box.clear()
            for spec in specs:
                text = "Synthetic" if spec == SYNTHETIC else os.path.basename(spec.rstrip("/"))
                self.dataset_box.addItem(text, spec)
                self.dataset_box.setItemData(
                    self.dataset_box.count() - 1, spec, Qt.ItemDataRole.ToolTipRole
                )
            self.dataset_box.insertSeparator(self.dataset_box.count())
            self.dataset_box.addItem("Open cache folder…", OPEN_ITEM)
            self.dataset_box.setCurrentIndex(self.dataset_box.findData(self.dataset_spec))
        if self.dataset is None:
            self.data_box.setTitle("Data set (synthetic)")
        else:
            self.data_box.setTitle(f"Data set ({self.dataset.name}:{self.dataset.split})")

    def _show_clip_range(self) -> None:
        if self.dataset is None:
            count = SYNTHETIC_CLIPS_PER_ACTION
        else:
            count = len(self.dataset.by_action.get(self.action, ())) or 1
        self.clip_spin.setRange(0, count - 1)
        self.clip_spin.setSuffix(f" of {count}")

    def _show_actions(self) -> None:
        try:
            names = self.sampler("a").class_names
        except ModelLoadError as exc:
            self.report_error("Could not load the model", str(exc))
            names = ()
        if self.dataset is not None and self.mode != CompareMode.MODELS:
            # Browse the cache by action; those model A cannot make are listed, too (the
            # comparison then says so).
            names = self.dataset.actions
        current = self.action or self.main_state.action
        with QSignalBlocker(self.action_list):
            self.action_list.clear()
            self.action_list.addItems(list(names))
            matches = self.action_list.findItems(current, Qt.MatchFlag.MatchExactly)
            self.action_list.setCurrentItem(matches[0] if matches else self.action_list.item(0))
        self._show_clip_range()

    # --- the pair -----------------------------------------------------------------------

    def _on_action(self, *_args) -> None:
        self._show_clip_range()
        self.schedule()

    def schedule(self, *_args) -> None:
        """Make the pair once the controls were still for a bit (on the worker)."""
        self.generator.schedule()

    def _job(self) -> Job:
        """The pair the controls describe, as a job for the worker. What can be checked
        without sampling (the action, the models, the data set) is checked here: raises
        ValueError (`SamplingError`, `ModelLoadError`)."""
        action, seed = self.action, self.seed_spin.value()
        if not action:
            raise ValueError("choose an action")
        request = SampleRequest(action, (seed,))
        model_a = self.sampler("a")
        model_a.check(request)
        name_a = display_name(self.sources["a"])
        title_a = f"{name_a} · seed {seed}"
        mode = self.mode
        if mode == CompareMode.REAL:
            index, persons, cached = self.clip_spin.value(), model_a.persons, None
            if self.dataset is None:
                label = f"real · clip {index}"
            else:
                if self.dataset.persons != persons:
                    raise ValueError(
                        f"the data set holds {self.dataset.persons}-person clips, model A "
                        f"makes {persons}-person motions"
                    )
                cached = self.dataset.clip(action, index)
                label = f"real · {self.dataset.name} · {cached.metadata.get('name', index)}"
            titles = (label, f"generated · seed {seed}")

            def real_and_generated() -> Clip:
                real = cached if cached is not None else real_clip(action, persons, index)
                return _pair_clip(real, model_a.serve(request)[0], titles, mode, model=name_a)

            return real_and_generated
        if mode == CompareMode.NEAREST:
            return self._nearest_job(action, request, model_a, f"seed {seed}")
        model_b = self.sampler("b")
        model_b.check(request)
        titles = (f"A · {title_a}", f"B · {display_name(self.sources['b'])} · seed {seed}")

        def model_a_and_b() -> Clip:
            return _pair_clip(model_a.serve(request)[0], model_b.serve(request)[0], titles, mode)

        return model_a_and_b

    def _nearest_job(
        self, action: str, request: SampleRequest, model: MotionSampler, title: str
    ) -> Job:
        """The training clip of ``action`` nearest to model A's sample (aligned as the
        distance aligns it, placed in the sample's frame) | the sample."""
        persons, dataset = model.persons, self.dataset
        if dataset is not None:
            if dataset.persons != persons:
                raise ValueError(
                    f"the data set holds {dataset.persons}-person clips, model A makes "
                    f"{persons}-person motions"
                )
            dataset.clip(action, 0)  # raises when the data set has no clip of the action
        name = "synthetic" if dataset is None else f"{dataset.name}:{dataset.split}"

        def generated_and_nearest() -> Clip:
            generated = model.serve(request)[0]
            clips = self.training_clips(action, persons, dataset)
            if clips[0].skeleton.num_joints != generated.skeleton.num_joints:
                raise ValueError(
                    f"the data set's clips have {clips[0].skeleton.num_joints} joints, model A's "
                    f"{generated.skeleton.num_joints}"
                )
            found = nearest_training_clip(generated.joints, [c.joints for c in clips],
                                          generated.skeleton)  # fmt: skip
            real = clips[found.index]
            frames = generated.num_frames
            window = real.joints[:, found.start : found.start + frames]
            label = real.metadata.get("name", f"clip {found.index}")
            titles = (f"nearest · {label} · {found.distance:.3f} m", f"generated · {title}")
            placed = _placed_like(real, window, generated, found.order)
            return _pair_clip(placed, generated, titles, CompareMode.NEAREST, centre=False,
                              nearest=found, data=name)  # fmt: skip

        return generated_and_nearest

    def training_clips(
        self, action: str, persons: int, dataset: CacheClips | None = None
    ) -> list[Motion]:
        """The clips of ``action`` in ``dataset`` (None: the synthetic training set, seed
        `DATA_SEED`), cached; the nearest-clip search runs over them."""
        key = (SYNTHETIC if dataset is None else dataset.spec, action, persons)
        if key not in self._training_clips:
            if dataset is None:
                clips = [real_clip(action, persons, i) for i in range(SYNTHETIC_CLIPS_PER_ACTION)]
                for i, clip in enumerate(clips):
                    clip.metadata.setdefault("name", f"clip {i}")
            else:
                clips = list(dataset.by_action.get(action, ()))
            if not clips:
                raise ValueError(f"the data set has no clips of {action!r}")
            self._training_clips[key] = clips
        return self._training_clips[key]

    def refresh(self) -> bool:
        """Make and show the pair now, on the calling thread; failures are reported (the
        old pair stays). Returns whether a new pair is shown."""
        return self.generator.generate_here()

    def _on_generated(self, clip: Clip) -> None:
        (left, right), titles = clip.samples, clip.metadata["titles"]
        found: NearestClip | None = clip.metadata.get("nearest")
        if found is not None:
            self.info_label.setText(
                f"Nearest {clip.metadata['data']} training clip of {right.action}: "
                f"{left.metadata.get('name', found.index)}, frames {found.start + 1}–"
                f"{found.start + left.num_frames}.\nDistance {found.distance:.3f} m: mean "
                "per-joint position error after aligning root position and heading."
            )
            return
        lines = [f"{titles[0]}: {left.num_frames} frames",
                 f"{titles[1]}: {right.num_frames} frames"]  # fmt: skip
        if "model" in clip.metadata:
            lines.append(f"generated by model A, {clip.metadata['model']}")
        self.info_label.setText("\n".join(lines))

    @property
    def nearest(self) -> NearestClip | None:
        """The nearest training clip on screen (in the nearest-clip mode), else None."""
        clip = self.state.clip
        return None if clip is None else clip.metadata.get("nearest")

    def flush(self) -> bool:
        """Make a scheduled pair now and wait until it is shown (tests)."""
        return self.generator.flush()

    def close_view(self) -> None:
        """Stop sampling and the clock; free the render window (while its GL context
        exists)."""
        self.generator.close()
        self.clock.stop()
        self.state.set_playing(False)
        self.view.close_plotter()


def _pair_clip(
    left: Motion, right: Motion, titles: tuple[str, str], mode: CompareMode, *,
    centre: bool = True, **metadata,
) -> Clip:  # fmt: skip
    """Both sides (centred on the ground unless told otherwise) in one `Clip` (its
    ``motion`` is the longer side); ``metadata`` goes into the clip's."""
    if centre:
        left, right = centred(left), centred(right)
    longest = left if left.num_frames >= right.num_frames else right
    return Clip(
        motion=longest,
        samples=(left, right),
        persons_per_sample=left.num_persons,
        metadata={"titles": titles, "mode": mode.value, **metadata},
    )


def _placed_like(real: Motion, window: np.ndarray, generated: Motion, order) -> Motion:
    """The real ``window`` aligned as the distance aligns it (`core.memorisation.canonical`:
    root position and heading), then placed in the generated sample's frame, its persons
    in the generated sample's order: the two sides overlap where they agree, and their mean
    per-joint distance is the distance shown."""
    matched = generated.joints[list(order)]  # generated person order[i] ↔ real person i
    shift, rotation = canonical_transform(matched, generated.skeleton)
    placed = canonical(window, generated.skeleton) @ rotation + shift
    placed = placed[np.argsort(order)]
    return Motion(placed.astype(np.float32), real.skeleton, real.fps, real.action, real.seed,
                  dict(real.metadata))  # fmt: skip


def _same_length(titles) -> tuple[str, ...]:
    """The titles padded with spaces to one length: a title that does not fit its view is
    drawn smaller (`TITLE_FONT_PX` at most); in a monospaced font, titles of one length
    have one width, so both sides shrink alike."""
    width = max(len(t) for t in titles)
    return tuple(t.ljust(width) for t in titles)


def _compact_combo(parent: QWidget) -> QComboBox:
    """A combo box that asks for little width (long entries are elided) so that the form's
    labels keep theirs."""
    box = QComboBox(parent)
    box.setSizeAdjustPolicy(QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
    box.setMinimumContentsLength(12)
    return box
