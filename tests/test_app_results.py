"""The Results tab: `core.evaluation.evaluate` of the loaded model on a worker, its table
and per-class bar charts (a click on a class selects it in the Generation panel), reports
of ``main.py evaluate --out`` opened in the same view, another model's report refused.

Cheap by construction: a baseline model trained for 2 iterations, an untrained 32-d
recogniser and 4 synthetic clips per action (`app_models`)."""

from __future__ import annotations

import json

import pytest
import shiboken6
from app_models import baseline_model, tiny_inputs
from PySide6.QtCore import QCoreApplication, QEvent, QPointF, Qt

from app.errors import message_box_reporter
from app.main_window import COMPARE_TAB, RESULTS_TAB, MainWindow
from app.models import load_model
from app.panels.results import (
    METRIC_ROWS,
    EvaluationSettings,
    ResultsPanel,
    confusion_summary,
    format_metric,
    run_evaluation,
)
from app.settings import LabSettings
from app.state import AppState

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]

SETTINGS = EvaluationSettings(per_class=2, repeats=2, real_clips=4)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory) -> str:
    return str(baseline_model(tmp_path_factory, "actor", persons=2))


@pytest.fixture(scope="module")
def make_inputs(tmp_path_factory):
    return tiny_inputs(tmp_path_factory, persons=2)


@pytest.fixture(scope="module")
def expected(model_path, make_inputs) -> dict:
    """`core.evaluation.evaluate` of the model with the panel's settings, run directly."""
    sampler = load_model(model_path)
    return run_evaluation(sampler, make_inputs(sampler, SETTINGS), SETTINGS)


def _set(panel: ResultsPanel, settings: EvaluationSettings) -> None:
    panel.per_class_spin.setValue(settings.per_class)
    panel.repeats_spin.setValue(settings.repeats)
    panel.real_clips_spin.setValue(settings.real_clips)
    assert panel.settings == settings


def _assert_shows(panel: ResultsPanel, report: dict) -> None:
    for _, key, style in METRIC_ROWS:
        for column, part in enumerate(("generated", "real")):
            assert panel.cell(key, column) == format_metric(report[part][key], style), key
    names = report["class_names"]
    chart = panel.accuracy_chart
    assert chart.class_names == tuple(names)
    for i, name in enumerate(names):
        assert chart.generated[i] == pytest.approx(
            100 * report["generated"]["per_class"][name]["accuracy"]
        )
        assert chart.real[i] == pytest.approx(100 * report["real"]["per_class"][name]["accuracy"])
        assert panel.fid_chart.generated[i] == pytest.approx(
            report["generated"]["per_class"][name]["fid"]
        )
    assert panel.confusion_label.text() == confusion_summary(report)
    assert panel.confusion_label.text().startswith("Generated samples ")


def test_the_confusion_line_lists_classes_taken_for_another_at_least_a_tenth_of_the_time():
    def report(predicted: dict) -> dict:
        per_class = {
            name: {"samples": 100, "predicted": counts} for name, counts in predicted.items()
        }
        return {"class_names": list(predicted), "generated": {"per_class": per_class}}

    mixed = report({
        "push": {"hug": 71, "point_at": 16, "push": 13},
        "follow": {"follow": 72, "push": 24, "hug": 4},
        "hug": {"hug": 91, "push": 9},
    })  # fmt: skip
    assert confusion_summary(mixed) == (
        "Generated samples most often taken for another class: push → hug 71%, follow → push 24%"
    )
    clean = report({"push": {"push": 95, "hug": 5}, "hug": {"hug": 100}})
    assert confusion_summary(clean) == (
        "Generated samples taken for another class: none as often as 10%"
    )
    older = {"class_names": ["push"], "generated": {"per_class": {"push": {"samples": 100}}}}
    assert confusion_summary(older) == ""


def _close(widget) -> None:
    widget.close()
    widget.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    assert not shiboken6.isValid(widget)


def test_evaluates_on_a_worker_and_shows_core_evaluations_values(
    qtbot, model_path, make_inputs, expected
) -> None:
    state = AppState()
    state.set_model(load_model(model_path), model_path)
    errors = []
    panel = ResultsPanel(state, lambda *e: errors.append(e), make_inputs=make_inputs)
    panel.show()
    qtbot.waitExposed(panel)
    try:
        _set(panel, SETTINGS)
        stages = []
        panel.runner.progress.connect(lambda stage, done, total: stages.append(stage))
        with qtbot.waitSignal(panel.runner.finished, timeout=60_000):
            assert panel.evaluate()
            assert panel.runner.running and not panel.evaluate_button.isEnabled()
        assert errors == [] and not panel.runner.running
        assert {"generating", "features", "memorisation"} <= set(stages)
        assert panel.report["generated"]["fid_w"] == pytest.approx(expected["generated"]["fid_w"])
        assert panel.report["memorisation"] == pytest.approx(expected["memorisation"])
        _assert_shows(panel, expected)
        assert "model.safetensors · ACTOR" in panel.header_label.text()
        assert "ratio" in panel.memorisation_label.text()
        apart = expected["separation"]  # two persons: the closest pair is measured
        assert panel.report["separation"] == pytest.approx(apart)
        assert f"generated median {apart['generated_median_m']:.3f} m" in (
            panel.separation_label.text()
        )
    finally:
        panel.close_runner()
        _close(panel)


def _window(qtbot, model_path: str, make_inputs) -> MainWindow:
    """The lab window with the baseline model opened in the Generation panel's chooser."""
    window = MainWindow(
        AppState(), settings=LabSettings(), threaded=False, manual_clock=True,
        report_error=message_box_reporter(None),  # dialogs (not parented: no cycle)
    )  # fmt: skip
    window.resize(1200, 800)
    window.show()
    qtbot.waitExposed(window)
    assert window.generation_panel.open_model(model_path)
    window.results_panel.make_inputs = make_inputs
    return window


def test_the_model_chooser_lists_a_baseline_and_a_class_click_selects_the_class(
    qtbot, model_path, make_inputs, expected
) -> None:
    window = _window(qtbot, model_path, make_inputs)
    try:
        _chooser_and_class_clicks(qtbot, window, model_path, expected)
    finally:
        _close(window)


def _chooser_and_class_clicks(qtbot, window, model_path, expected) -> None:
    box = window.generation_panel.model_box
    assert box.currentData() == model_path
    assert box.currentText().endswith("model.safetensors · ACTOR")
    window.tabs.setCurrentIndex(RESULTS_TAB)
    panel = window.results_panel
    _set(panel, SETTINGS)
    assert panel.evaluate()  # on the GUI thread (threaded=False)
    _assert_shows(panel, expected)

    names = expected["class_names"]
    for chart, row in ((panel.accuracy_chart, 3), (panel.fid_chart, 5)):
        scene_point = chart.getViewBox().mapViewToScene(QPointF(*chart.row_centre(row)))
        point = chart.mapFromScene(scene_point)
        qtbot.mouseClick(chart.viewport(), Qt.MouseButton.LeftButton, pos=point)
        assert window.state.action == names[row]
        assert window.generation_panel.action_list.currentItem().text() == names[row]

    # The Compare tab hides the Generation dock (one seed box on screen), the others show it.
    assert window.generation_dock.isVisible()
    window.tabs.setCurrentIndex(COMPARE_TAB)
    assert not window.generation_dock.isVisible()
    window.tabs.setCurrentIndex(RESULTS_TAB)
    assert window.generation_dock.isVisible()


def test_reports_open_and_another_models_report_is_refused_with_a_dialog(
    qtbot, model_path, make_inputs, expected, tmp_path, monkeypatch
) -> None:
    window = _window(qtbot, model_path, make_inputs)
    try:
        _reports(window, expected, tmp_path, monkeypatch)
    finally:
        _close(window)


def _reports(window, expected, tmp_path, monkeypatch) -> None:
    dialogs = []
    monkeypatch.setattr(
        "app.errors.QMessageBox.critical", lambda parent, title, text: dialogs.append((title, text))
    )
    panel = window.results_panel
    good = tmp_path / "report.json"
    good.write_text(json.dumps({**expected, "real_split": "test"}, indent=2) + "\n")
    panel.ask_report_path = lambda: str(good)
    panel.open_button.click()
    assert dialogs == [] and panel.report["generated"] == expected["generated"]
    _assert_shows(panel, expected)

    other = dict(expected, persons=1, class_names=expected["class_names"][:5])
    wrong = tmp_path / "other.json"
    wrong.write_text(json.dumps(other))
    garbled = tmp_path / "garbled.json"
    garbled.write_text("{not json")
    for path in (wrong, garbled):
        panel.ask_report_path = lambda path=path: str(path)
        panel.open_button.click()
    assert [title for title, _ in dialogs] == ["Cannot open the report"] * 2
    assert all("\n" not in text for _, text in dialogs)
    assert "another model" in dialogs[0][1] and "1 person(s), the model 2" in dialogs[0][1]
    assert str(garbled) in dialogs[1][1] and "not valid JSON" in dialogs[1][1]
    _assert_shows(panel, expected)  # the view keeps what it showed


def _two_split_cache(folder, persons: int = 2) -> None:
    """A prepared cache with a ``train`` (4 clips) and a ``test`` (2 clips) split."""
    from toy_data import toy_motions

    from core.data.cache import CacheWriter
    from core.data.prepare import limb_clip
    from core.skeleton import NTU25

    with CacheWriter(folder, dataset="toy", name="toy2", skeleton=NTU25,
                     representation="limbs", persons=persons, fps=30.0) as writer:  # fmt: skip
        for i, motion in enumerate(toy_motions(persons, 6)):
            writer.add(limb_clip(motion, f"clip{i}", "train" if i < 4 else "test", f"c{i % 2}"))
        writer.commit(("c0", "c1"))


def test_a_chosen_cache_and_recogniser_are_what_the_model_is_measured_against(
    qtbot, tmp_path, tmp_path_factory
) -> None:
    from app_models import tiny_recognizer

    from app.panels.results import default_inputs

    cache, recognizer = tmp_path / "cache", tiny_recognizer(tmp_path_factory, persons=2)
    _two_split_cache(cache)
    panel = ResultsPanel(AppState(), lambda *e: None)
    asked = iter([None, str(cache)])  # cancelled first: the previous choice comes back
    panel.ask_cache_folder = lambda: next(asked)
    panel.ask_recognizer_path = lambda: str(recognizer)
    open_data = panel.data_box.findData(None)
    panel._choose(panel.data_box, open_data)
    assert panel.settings.data == "synthetic" and panel.data_box.currentIndex() == 0
    panel._choose(panel.data_box, open_data)
    panel._choose(panel.recognizer_box, panel.recognizer_box.findData(None))
    settings = panel.settings
    assert (settings.data, settings.recognizer) == (str(cache), str(recognizer))
    assert not panel.real_clips_spin.isEnabled()
    assert panel.data_box.currentText() == "cache"

    class TwoPersons:  # default_inputs needs the model's person count only
        persons = 2

    inputs = default_inputs(TwoPersons(), settings)
    assert len(inputs.real.clips) == 2 and len(inputs.training.clips) == 4
    assert inputs.recognizer.source.endswith("recognizer.safetensors")
    bad = EvaluationSettings(data=str(tmp_path / "nowhere"))
    with pytest.raises(ValueError, match="nowhere"):
        default_inputs(TwoPersons(), bad)
    _close(panel)
