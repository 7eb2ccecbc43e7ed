"""The training panel: start, pause, continue, stop (with a checkpoint), resume a run folder,
live plots, preview, training on a prepared cache, and closing the window while training.

A factory injects a tiny generator and discriminator on a toy data set (or on the prepared
cache the request names), so an iteration takes milliseconds; the training really runs on
the controller's worker thread.
"""

from __future__ import annotations

import json

import pytest
import shiboken6
from PySide6.QtCore import QCoreApplication, QEvent
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset, write_toy_cache

from app.main_window import MainWindow
from app.panels.training import _CURVES, OPEN_CACHE, SYNTHETIC, TrainingPanel, format_duration
from app.settings import LabSettings
from app.training import (
    TrainingController,
    TrainingRequest,
    TrainingStatus,
    rate_and_eta,
    run_data,
)
from core.data.cache import CACHE_FORMAT, CACHE_VERSION
from core.data.dataset import load_dataset
from core.sampling import MotionSampler
from core.training import Trainer

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]

WAIT_MS = 20000


@pytest.fixture(scope="module")
def dataset():
    return toy_dataset(persons=2)


@pytest.fixture
def factory(dataset):
    built: list[TrainingRequest] = []

    def make(request: TrainingRequest) -> Trainer:
        built.append(request)
        data = dataset if request.data == SYNTHETIC else load_dataset(request.data, request.persons)
        return Trainer(data, request.out_dir, request.training_config(),
                       generator_config=small_generator_config(data),
                       discriminator_widths=SMALL_D_WIDTHS)  # fmt: skip

    make.built = built
    return make


@pytest.fixture
def panel(qtbot, tmp_path, factory):
    errors: list[tuple[str, str]] = []
    controller = TrainingController(factory)
    widget = TrainingPanel(controller, LabSettings(), lambda t, m: errors.append((t, m)))
    widget.errors = errors
    widget.folder_edit.setText(str(tmp_path / "run"))
    widget.iterations_spin.setValue(100_000)  # never ends on its own
    widget.batch_spin.setValue(4)
    widget.checkpoint_spin.setValue(100_000)
    widget.persons_box.setCurrentIndex(widget.persons_box.findData(2))
    widget.kernels_box.setCurrentIndex(widget.kernels_box.findData("reference"))  # no compiling
    widget.show()
    yield widget
    controller.stop_and_wait(WAIT_MS)
    assert not controller.active
    widget.close()
    widget.deleteLater()
    controller.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    assert not shiboken6.isValid(widget) and not shiboken6.isValid(controller)


def test_start_pause_continue_stop_then_resume(qtbot, panel, tmp_path) -> None:
    controller, run = panel.controller, tmp_path / "run"
    panel.start_button.click()
    assert controller.active and not panel.start_button.isEnabled()
    qtbot.waitUntil(lambda: controller.last_iteration >= 5, timeout=WAIT_MS)
    assert controller.status == TrainingStatus.RUNNING
    assert "it/s" in panel.status_label.text() and "ETA" in panel.status_label.text()

    with qtbot.waitSignal(controller.held, timeout=WAIT_MS) as held:
        panel.pause_button.click()
        assert controller.status == TrainingStatus.PAUSED
        assert panel.pause_button.text() == "Continue"
    paused_at = held.args[0]
    assert controller.last_iteration == paused_at  # its progress came before it held
    assert f"paused: iteration {paused_at}/" in panel.status_label.text()
    qtbot.wait(300)
    assert controller.last_iteration == paused_at  # the worker stopped pulling
    panel.pause_button.click()
    assert controller.status == TrainingStatus.RUNNING
    qtbot.waitUntil(lambda: controller.last_iteration > paused_at + 2, timeout=WAIT_MS)

    panel.refresh_plots()
    for key in ("d_loss", "g_loss", "d_real", "d_fake", "rate"):
        assert panel.point_count(key) >= 3, key
    panel.stop_button.click()
    assert controller.status == TrainingStatus.STOPPING
    qtbot.waitUntil(lambda: not controller.active, timeout=WAIT_MS)
    stopped_at = controller.last_iteration
    assert (run / "model.safetensors").is_file() and (run / "training_state.safetensors").is_file()
    logged = [json.loads(line)["iteration"] for line in (run / "metrics.jsonl").open()]
    assert logged == list(range(1, stopped_at + 1))  # log_every = 1
    assert MotionSampler.load(run / "model.safetensors").info["iteration"] == stopped_at
    assert panel.resume_button.isEnabled() and panel.start_button.isEnabled()

    panel.start_button.click()  # the folder already holds a run
    assert panel.errors and "already holds a run" in panel.errors[-1][1]
    assert not controller.active

    panel.resume_button.click()
    assert controller.active
    qtbot.waitUntil(lambda: controller.last_iteration >= stopped_at + 3, timeout=WAIT_MS)
    panel.refresh_plots()
    assert panel.point_count("d_loss") >= stopped_at + 3  # the history came back
    assert controller.stop_and_wait(WAIT_MS)
    assert controller.last_iteration > stopped_at
    assert panel.errors[1:] == []


def test_a_run_folder_shows_its_own_settings_for_resume(qtbot, panel, tmp_path) -> None:
    controller, run = panel.controller, tmp_path / "run"
    panel.iterations_spin.setValue(90_000)
    panel.batch_spin.setValue(3)
    panel.checkpoint_spin.setValue(70_000)
    panel.start_button.click()
    qtbot.waitUntil(lambda: controller.last_iteration >= 2, timeout=WAIT_MS)
    assert controller.stop_and_wait(WAIT_MS)
    assert json.loads((run / "run.json").read_text())["training"]["batch_size"] == 3

    broken = tmp_path / "broken"  # a run whose description cannot be read: nothing changes
    broken.mkdir()
    (broken / "training_state.safetensors").write_bytes(b"")
    (broken / "run.json").write_text("{not json")
    panel.ask_folder = lambda start: str(broken)
    for spin, value in ((panel.iterations_spin, 11), (panel.batch_spin, 5),
                        (panel.checkpoint_spin, 13)):  # fmt: skip
        spin.setValue(value)
    panel.browse_button.click()
    values = (
        panel.iterations_spin.value(),
        panel.batch_spin.value(),
        panel.checkpoint_spin.value(),
    )
    assert values == (11, 5, 13)

    panel.persons_box.setCurrentIndex(panel.persons_box.findData(3))
    panel.folder_edit.setText(str(run))
    panel.folder_edit.editingFinished.emit()  # typed in: the run's own values come back
    values = (
        panel.iterations_spin.value(),
        panel.batch_spin.value(),
        panel.checkpoint_spin.value(),
    )
    assert values == (90_000, 3, 70_000) and panel.persons_box.currentData() == 2
    panel.resume_button.click()
    assert controller.active
    assert (controller.request.iterations, controller.request.batch_size) == (90_000, 3)
    assert controller.stop_and_wait(WAIT_MS)

    settings = LabSettings()
    settings.training_folder = str(run)  # a new window on the last run folder shows them too
    again = TrainingPanel(TrainingController(panel.controller.factory), settings, print)
    assert (again.iterations_spin.value(), again.batch_spin.value()) == (90_000, 3)
    again.deleteLater()
    assert panel.errors == []


def test_preview_asks_for_a_fresh_checkpoint(qtbot, panel, tmp_path) -> None:
    panel.preview_button.click()  # nothing trained yet
    assert panel.errors and panel.errors[0][0] == "Nothing to preview"
    panel.start_button.click()
    qtbot.waitUntil(lambda: panel.controller.last_iteration >= 2, timeout=WAIT_MS)
    with qtbot.waitSignal(panel.preview_requested, timeout=WAIT_MS) as signal:
        panel.preview_button.click()
    path = signal.args[0]
    assert path == str(tmp_path / "run" / "model.safetensors")
    assert MotionSampler.load(path).info["iteration"] >= 2
    panel.pause_button.click()  # while paused, the checkpoint is written at once
    with qtbot.waitSignal(panel.preview_requested, timeout=WAIT_MS):
        panel.preview_button.click()


def test_a_bad_run_folder_is_reported(panel, tmp_path) -> None:
    (tmp_path / "file").write_text("x")
    panel.folder_edit.setText(str(tmp_path / "file"))
    assert not panel.start()
    assert "is a file" in panel.errors[-1][1]
    panel.folder_edit.setText(str(tmp_path / "empty"))
    assert not panel.start(resume=True)
    assert "no training state" in panel.errors[-1][1]
    assert not panel.controller.active


def pick(box, data) -> None:
    """Choose the item of ``data`` in a combo box as a user does (``activated`` fires)."""
    box.setCurrentIndex(box.findData(data))
    box.activated.emit(box.currentIndex())


def person_choices(panel: TrainingPanel) -> list[int]:
    return [panel.persons_box.itemData(i) for i in range(panel.persons_box.count())]


def test_train_on_a_prepared_cache(qtbot, panel, factory, tmp_path) -> None:
    cache = tmp_path / "cache"
    write_toy_cache(cache, persons=1, clips=6, classes=2)
    starts: list[str] = []
    panel.ask_cache_folder = lambda start: starts.append(start) or str(cache)
    assert panel.data_spec == SYNTHETIC and panel.persons_box.currentData() == 2
    pick(panel.data_box, OPEN_CACHE)
    assert panel.errors == [] and starts == [""]
    assert panel.data_spec == str(cache) and panel.data_box.currentText() == "cache"
    assert (
        panel.data_info.text() == "toycache · 1 person · 6 train clips\n2 classes: class0, class1"
    )
    assert person_choices(panel) == [1] and panel.persons_box.currentData() == 1  # aligned
    assert panel.settings.training_cache == str(cache)

    panel.start_button.click()
    assert panel.controller.active
    qtbot.waitUntil(lambda: panel.controller.last_iteration >= 2, timeout=WAIT_MS)
    request = factory.built[-1]
    assert request.data == str(cache) and request.persons == 1
    panel.stop_button.click()
    qtbot.waitUntil(lambda: not panel.controller.active, timeout=WAIT_MS)
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["dataset"] == "toycache:train" and run["persons"] == 1
    assert run["class_names"] == ["class0", "class1"]
    assert run_data(run, SYNTHETIC) == f"{cache}:train"  # a resume trains on the cache again
    assert (tmp_path / "run" / "model.safetensors").is_file() and panel.errors == []

    # Back to the synthetic data set: every person count again; the cache stays on offer.
    pick(panel.data_box, SYNTHETIC)
    assert panel.request().data == SYNTHETIC and person_choices(panel) == [1, 2, 3, 4, 5]
    assert panel.persons_box.currentData() == 1 and panel.data_box.findData(str(cache)) > 0


def test_a_folder_that_is_no_cache_is_refused(panel, tmp_path) -> None:
    cache, plain, broken = tmp_path / "cache", tmp_path / "plain", tmp_path / "broken"
    write_toy_cache(cache, persons=3, clips=3)
    assert panel.set_data(str(cache)) and person_choices(panel) == [3]
    plain.mkdir()
    broken.mkdir()
    manifest = {"format": CACHE_FORMAT, "version": CACHE_VERSION, "name": "x", "classes": ["a"]}
    (broken / "manifest.json").write_text(json.dumps(manifest))
    answers = iter([str(plain), str(broken), str(tmp_path / "missing"), None])
    panel.ask_cache_folder = lambda start: next(answers)
    for _ in range(4):  # the last one is cancelled: nothing to report
        pick(panel.data_box, OPEN_CACHE)
    assert [title for title, _ in panel.errors] == ["Could not open the data set"] * 3
    assert panel.errors[0][1].startswith(f"{plain}: not a prepared cache (manifest.json not")
    assert panel.errors[1][1].startswith(f"{broken / 'manifest.json'}: field 'dataset' must be")
    assert panel.errors[2][1].startswith(f"{tmp_path / 'missing'}: cache folder not found")
    # The previous choice stays, in the box and in the request.
    assert panel.data_spec == str(cache) and panel.data_box.currentData() == str(cache)
    assert person_choices(panel) == [3] and "toycache" in panel.data_info.text()
    assert panel.request().data == str(cache) and panel.request().persons == 3


def test_kernels_and_precision_go_to_new_runs_only(panel) -> None:
    assert [panel.kernels_box.itemData(i) for i in range(panel.kernels_box.count())] == [
        "reference",
        "fast",
    ]
    assert panel.precision_box.currentData() == "auto"
    panel.precision_box.setCurrentIndex(panel.precision_box.findData("fp32"))
    request = panel.request()
    panel.ema_spin.setValue(0.99)
    panel.eval_spin.setValue(0)
    panel.warmup_spin.setValue(30)
    panel.ramp_spin.setValue(200)
    assert request.options == {"kernels": "reference", "precision": "fp32"} | {
        "ema_decay": 0.0,
        "eval_every": 500,
    }
    request = panel.request()
    config = request.training_config()
    assert (config.kernels, config.precision) == ("reference", "fp32")
    assert (config.ema_decay, config.eval_every, config.d_warmup) == (0.99, 0, 30)
    assert config.g_lr_warmup == 200
    assert panel.request(resume=True).options == {}  # a resumed run keeps its own


def curve_colour(key: str) -> tuple[int, int, int]:
    pen = _CURVES[key][2]
    return int(pen[1:3], 16), int(pen[3:5], 16), int(pen[5:7], 16)


def pixels_near(plot, x: float, y: float, colour: tuple[int, int, int]) -> int:
    """How many pixels within 4 of the data point ``(x, y)`` of ``plot`` (a PlotWidget), as
    drawn now, are within 8 levels of ``colour``."""
    import numpy as np
    from PySide6.QtCore import QPointF
    from PySide6.QtGui import QImage

    image = plot.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    rows = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), -1)
    rgb = rows[:, : image.width() * 3].reshape(image.height(), image.width(), 3).astype(int)
    at = plot.mapFromScene(plot.getPlotItem().vb.mapViewToScene(QPointF(x, y)))
    patch = rgb[max(at.y() - 4, 0) : at.y() + 5, max(at.x() - 4, 0) : at.x() + 5]
    return int((np.abs(patch - np.array(colour)).max(-1) <= 8).sum())


def test_validation_scores_are_plotted_live_and_from_a_resumed_log(panel) -> None:
    from core.training import Progress

    step = dict(total=10, d_loss=1.0, g_loss=0.5, d_real=0.1, d_fake=-0.1, seconds=0.1)
    scores = {"iteration": 2, "val_accuracy": 0.5, "val_fid_w": 3.0, "val_fid_m": 4.0,
              "raw_val_accuracy": 0.4, "raw_val_fid_w": 5.0, "raw_val_fid_m": 6.0,
              "val_fid_a": 7.0, "val_closest_pair_ratio": 0.25,
              "val_diversity_ratio": 0.75, "val_worst_class": "kick",
              "val_worst_class_accuracy": 0.25}  # fmt: skip
    panel._on_progress(Progress(1, **step))
    panel._on_progress(Progress(2, validation=scores, **step))
    panel.refresh_plots()
    assert panel.point_count("d_loss") == 2 and panel.point_count("val_fid_w") == 1
    _, accuracy = panel.curves["val_accuracy"].getData()
    assert list(accuracy) == [50.0]
    assert panel.series["val_fid_a"] == ([2.0], [7.0])  # several persons: FID^a beside FID_w
    assert panel.point_count("val_fid_a") == 1 and panel.point_count("raw_val_fid_a") == 0
    assert panel.series["val_closest_pair_ratio"] == ([2.0], [0.25])  # the ratios' plot
    assert panel.series["val_diversity_ratio"] == ([2.0], [0.75])
    assert panel.series["val_worst_class_accuracy"] == ([2.0], [25.0])  # per cent
    accuracy_plot = panel.plots["accuracy"].getPlotItem()
    assert panel.curves["val_worst_class_accuracy"] in accuracy_plot.listDataItems()
    ratios = panel.plots["ratios"].getPlotItem()
    assert panel.curves["val_diversity_ratio"] in ratios.listDataItems()
    assert panel.curves["val_closest_pair_ratio"] in ratios.listDataItems()
    # one score so far: each weight set's point is drawn (a line of one point would not be),
    # and nothing of its colour is there once the plots are cleared
    drawn = [("accuracy", "val_accuracy", 50.0), ("accuracy", "raw_val_accuracy", 40.0),
             ("ratios", "val_diversity_ratio", 0.75)]  # fmt: skip
    with_point = [pixels_near(panel.plots[p], 2.0, y, curve_colour(k)) for p, k, y in drawn]
    panel.clear_plots()
    cleared = [pixels_near(panel.plots[p], 2.0, y, curve_colour(k)) for p, k, y in drawn]
    assert all(n >= 3 for n in with_point) and cleared == [0, 0, 0], (with_point, cleared)
    for row in ({"iteration": 1, **step}, scores):  # the lines of metrics.jsonl
        panel._append(row["iteration"], row, rate=None)
    panel._dirty = True
    panel.refresh_plots()
    assert panel.point_count("d_loss") == 1 and panel.point_count("raw_val_fid_w") == 1


def test_the_default_factory_says_why_a_run_is_not_scored(tmp_path) -> None:
    from app.training import default_trainer_factory

    cache = tmp_path / "cache"
    write_toy_cache(cache, persons=2)
    request = TrainingRequest(tmp_path / "run", data=str(cache), persons=2, batch_size=4,
                              options={"kernels": "reference", "eval_every": 5})  # fmt: skip
    trainer = default_trainer_factory(request)
    assert trainer.scorer is None and trainer.config.eval_every == 0
    assert len(trainer.notes) == 1 and "no 'val' split" in trainer.notes[0]


def test_rate_eta_and_durations() -> None:
    assert rate_and_eta([(0.0, 0)], 100) == (None, None)
    rate, eta = rate_and_eta([(0.0, 10), (2.0, 30)], 130)
    assert rate == pytest.approx(10.0) and eta == pytest.approx(10.0)
    assert format_duration(None) == "–" and format_duration(75) == "1 min 15 s"
    assert format_duration(3 * 3600 + 60) == "3 h 01 min"


def test_closing_the_window_during_training(qtbot, tmp_path, factory) -> None:
    answers = [False, True]
    window = MainWindow(
        settings=LabSettings(),
        trainer_factory=factory,
        confirm_close_training=lambda: answers.pop(0),
        threaded=False,
        manual_clock=True,
        report_error=lambda title, text: pytest.fail(f"{title}: {text}"),
    )
    window.show()
    qtbot.waitExposed(window)
    panel = window.training_panel
    panel.folder_edit.setText(str(tmp_path / "run"))
    panel.persons_box.setCurrentIndex(panel.persons_box.findData(2))
    panel.batch_spin.setValue(4)
    panel.iterations_spin.setValue(100_000)
    panel.kernels_box.setCurrentIndex(panel.kernels_box.findData("reference"))  # no compiling
    panel.start_button.click()
    qtbot.waitUntil(lambda: window.training_controller.last_iteration >= 2, timeout=WAIT_MS)

    with qtbot.waitSignal(panel.preview_requested, timeout=WAIT_MS):
        panel.preview_button.click()
    assert window.generator.flush()
    assert window.state.model_source == str(tmp_path / "run" / "model.safetensors")
    assert window.viewport.scene is not None and len(window.viewport.scene.persons) == 2

    window.close()  # declined: the window stays and training goes on
    assert window.isVisible() and window.training_controller.active
    window.close()  # accepted: stop with a checkpoint, then close
    assert not window.isVisible() and not window.training_controller.active
    saved = MotionSampler.load(tmp_path / "run" / "model.safetensors").info["iteration"]
    assert saved == window.training_controller.last_iteration
    assert answers == []
    window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    assert not shiboken6.isValid(window)


def test_the_model_box_offers_the_kinds_and_the_ablation_switches(qtbot, panel, tmp_path):
    """Switches that do not apply to the kind or the persons are disabled with a reason;
    the chosen ones reach the request, the training config and the trained run."""
    from app.panels.training import SWITCHES

    kinds = [panel.model_box.itemData(i) for i in range(panel.model_box.count())]
    assert kinds == ["actformer", "action2motion", "actor", "csgn"]
    boxes = panel.switch_widgets
    assert set(boxes) == {s.field for s in SWITCHES} == {
        "prior", "tokens", "positional_encoding", "interaction", "shared_latent",
        "discriminator_pooling", "two_view_loss",
    }  # fmt: skip
    # ActFormer, 2 persons: all apply but the two-view loss, which needs a concat+… D
    assert all(w.isEnabled() for name, w in boxes.items() if name != "two_view_loss")
    assert not boxes["two_view_loss"].isEnabled()
    assert "only for a two-view discriminator" in boxes["two_view_loss"].toolTip()
    boxes["two_view_loss"].setCurrentIndex(boxes["two_view_loss"].findData("separate"))
    assert "two_view_loss" not in panel.request().options  # off here: not sent
    pooling = boxes["discriminator_pooling"]
    pooling.setCurrentIndex(pooling.findData("concat+attention"))
    assert boxes["two_view_loss"].isEnabled()
    config = panel.request().training_config()
    assert (config.discriminator_pooling, config.two_view_loss) == ("concat+attention", "separate")
    boxes["two_view_loss"].setCurrentIndex(boxes["two_view_loss"].findData("joint"))
    pooling.setCurrentIndex(pooling.findData("concat"))
    assert panel.request().model_options == {} and "prior" not in panel.request().options

    panel.persons_box.setCurrentIndex(panel.persons_box.findData(1))
    for name in ("interaction", "shared_latent", "discriminator_pooling", "two_view_loss"):
        assert not boxes[name].isEnabled() and "needs several persons" in boxes[name].toolTip()
    pe = boxes["positional_encoding"]
    assert not pe.model().item(pe.findData("independent")).isEnabled()
    panel.model_box.setCurrentIndex(panel.model_box.findData("actor"))
    assert not any(w.isEnabled() for w in boxes.values())
    assert "not a switch of actor" in boxes["prior"].toolTip()
    panel.ramp_spin.setValue(50)  # a VAE kind: no discriminator, no warm-up or ramp sent
    assert not panel.ramp_spin.isEnabled() and "g_lr_warmup" not in panel.request().options
    panel.ramp_spin.setValue(0)
    panel.model_box.setCurrentIndex(panel.model_box.findData("csgn"))
    assert boxes["prior"].isEnabled() and not boxes["tokens"].isEnabled()

    panel.model_box.setCurrentIndex(panel.model_box.findData("actformer"))
    panel.persons_box.setCurrentIndex(panel.persons_box.findData(2))
    boxes["interaction"].setCurrentIndex(boxes["interaction"].findData("concat"))
    boxes["shared_latent"].setChecked(False)
    assert not boxes["shared_latent"].isEnabled()  # one token stream: one latent
    assert "one token stream" in boxes["shared_latent"].toolTip()
    boxes["interaction"].setCurrentIndex(boxes["interaction"].findData("iformer"))
    for name, value in (("prior", "gaussian"), ("tokens", "graphconv"),
                        ("positional_encoding", "sinusoidal"),
                        ("discriminator_pooling", "max")):  # fmt: skip
        boxes[name].setCurrentIndex(boxes[name].findData(value))
    request = panel.request()
    assert request.model == "actformer"
    assert request.model_options == {
        "tokens": "graphconv", "positional_encoding": "sinusoidal", "shared_latent": False
    }  # fmt: skip
    config = request.training_config()
    assert (config.prior, config.discriminator_pooling) == ("gaussian", "max")
    assert panel.request(resume=True).model_options == {}  # a resumed run keeps its own

    def factory(request: TrainingRequest) -> Trainer:  # the small model, with the switches
        data = toy_dataset(persons=request.persons, clips=4)
        cfg = small_generator_config(data, width=50, heads=5, **request.model_options)
        return Trainer(data, request.out_dir, request.training_config(), generator_config=cfg,
                       discriminator_widths=SMALL_D_WIDTHS, model=request.model)  # fmt: skip

    panel.controller.factory = factory
    panel.start_button.click()
    assert not boxes["tokens"].isEnabled() and not panel.model_box.isEnabled()  # running
    qtbot.waitUntil(lambda: panel.controller.last_iteration >= 1, timeout=WAIT_MS)
    assert panel.controller.stop_and_wait(WAIT_MS)
    info = json.loads((tmp_path / "run" / "model.json").read_text())
    assert (info["generator"]["tokens"], info["generator"]["shared_latent"]) == ("graphconv", False)
    assert info["generator"]["positional_encoding"] == "sinusoidal"
    assert (info["training"]["prior"], info["discriminator"]["pooling"]) == ("gaussian", "max")
    assert boxes["tokens"].isEnabled() and panel.errors == []


def test_the_default_factory_builds_the_kind_and_switches_of_the_request(tmp_path, monkeypatch):
    from app.training import default_trainer_factory
    from core.data import dataset as data

    toy = toy_dataset(persons=2, clips=4)
    monkeypatch.setattr(data, "load_dataset", lambda *args, **kwargs: toy)
    request = TrainingRequest(tmp_path / "run", persons=2, batch_size=2, model="actformer",
                              model_options={"interaction": "concat"},
                              options={"eval_every": 0, "discriminator_pooling": "avg"})  # fmt: skip
    trainer = default_trainer_factory(request)
    assert trainer.kind.name == "actformer" and trainer.g_config.interaction == "concat"
    assert trainer.d_config.pooling == "avg"


def test_a_new_run_can_start_from_a_model(qtbot, panel, factory, dataset, tmp_path) -> None:
    from core.training import TrainingConfig

    source = tmp_path / "src"
    Trainer(dataset, source, TrainingConfig(iterations=1, batch_size=4, precision="fp32"),
            generator_config=small_generator_config(dataset),
            discriminator_widths=SMALL_D_WIDTHS).run()  # fmt: skip
    panel.init_edit.setText(str(tmp_path / "missing.safetensors"))
    assert not panel.start()
    assert panel.errors[-1][1].endswith("missing.safetensors: model file not found ('Start from')")
    panel.init_edit.setText(str(source / "model.safetensors"))
    panel.start_button.click()
    qtbot.waitUntil(lambda: panel.controller.last_iteration >= 2, timeout=WAIT_MS)
    assert factory.built[-1].init_generator == source / "model.safetensors"
    panel.stop_button.click()
    qtbot.waitUntil(lambda: not panel.controller.active, timeout=WAIT_MS)
    run = json.loads((tmp_path / "run" / "run.json").read_text())["training"]
    assert run["init_generator"] == str(source / "model.safetensors")
    assert len(panel.errors) == 1  # the missing file only
    panel.start_button.setEnabled(True)
    assert panel.start(resume=True)  # 'Start from' is for new runs: a resume ignores it
    assert panel.controller.request.init_generator is None
