"""The Compare tab: a real data set clip next to a generated one, model A next to model B, one
clock for both sides (advanced by hand), linked cameras, its video export, and its sampling
worker (the Generate tab's `ClipGenerator`, serving `core.sampling.SampleRequest`s)."""

from __future__ import annotations

import shutil
import threading

import imageio_ffmpeg
import numpy as np
import pytest
import shiboken6
from app_models import baseline_model
from PIL import Image
from PySide6.QtCore import QCoreApplication, QEvent, Qt
from test_sampling import SINGLE_LENGTH_SCALE, single_length_scale_model

from app.main_window import MainWindow
from app.models import default_source, display_name, load_model
from app.panels.compare import (
    MODE_NAMES,
    TITLE_FONT_PX,
    CompareMode,
    ComparePanel,
    real_clip,
)
from app.settings import LabSettings
from app.state import AppState
from app.video_export import VideoExportDialog, VideoRequest, VideoSource, with_suffix
from core.data.cache import CacheWriter
from core.data.cache import Clip as CacheClip
from core.data.dataset import SYNTHETIC_CLIPS_PER_ACTION
from core.memorisation import canonical, nearest_training_distances
from core.prior import LengthScaleSpectrum
from core.sampling import DEFAULT_MODELS, SampleRequest
from core.skeleton import NTU25
from viewers.side_by_side import centred
from viewers.video import VideoSettings

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]

PERSONS = 2
ACTION = "hug"


@pytest.fixture(scope="module")
def sampler():
    if PERSONS not in DEFAULT_MODELS or not DEFAULT_MODELS[PERSONS].exists():
        pytest.skip("no default model for two persons")
    return load_model(default_source(PERSONS))


@pytest.fixture
def main_state(sampler) -> AppState:
    state = AppState()
    state.set_model(sampler, default_source(PERSONS))
    state.set_action(ACTION)
    return state


@pytest.fixture
def panel(qtbot, main_state, tmp_path):
    errors: list[tuple[str, str]] = []
    widget = ComparePanel(
        main_state,
        LabSettings(),
        lambda title, text: errors.append((title, text)),
        manual_clock=True,
        threaded=False,
    )
    widget.errors = errors
    widget.resize(900, 500)
    widget.show()
    qtbot.waitExposed(widget)
    yield widget
    widget.close_view()
    plotter = widget.view.plotter
    widget.close()
    widget.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    assert not shiboken6.isValid(widget)
    assert plotter._closed  # the VTK render window went with it


def shown(panel: ComparePanel, side: int) -> np.ndarray:
    """Joint points on screen on one side, ``(P, J, 3)``."""
    scene = panel.view.scene.scenes[side]
    return np.stack([np.asarray(p.joints.points) for p in scene.persons])


def test_real_next_to_generated_on_one_clock(panel, sampler) -> None:
    assert panel.action == ACTION and panel.mode == CompareMode.REAL
    panel.clip_spin.setValue(5)
    panel.seed_spin.setValue(3)
    assert panel.refresh() and panel.errors == []
    real, generated = panel.state.clip.samples
    expected_real = centred(real_clip(ACTION, PERSONS, 5))
    np.testing.assert_allclose(real.joints, expected_real.joints, atol=1e-6)
    np.testing.assert_allclose(
        generated.joints, centred(sampler.sample(ACTION, 3)).joints, atol=1e-5
    )
    titles = panel.view.scene.titles
    assert titles[0].rstrip() == "real · clip 5" and "seed 3" in titles[1]
    assert panel.view.scene.linked

    # One clock: both sides move together, the shorter one holds its last pose.
    state, clock = panel.state, panel.clock
    fps = state.fps
    lengths = [real.num_frames, generated.num_frames]
    assert state.num_frames == max(lengths)
    state.set_playing(True)
    for frames in (4, 17, min(lengths) + 3):
        clock.advance(1000 * (frames - state.frame) / fps)
        assert state.frame == frames
        for side, motion in enumerate((real, generated)):
            at = min(frames, motion.num_frames - 1)
            assert panel.view.scene.scenes[side].frame == at
            np.testing.assert_array_equal(shown(panel, side), motion.joints[:, at])
    assert panel.playback_bar.frame_label.text().strip() == f"{state.frame + 1}/{max(lengths)}"

    panel.clip_spin.setValue(6)
    panel.flush()
    assert not np.allclose(panel.state.clip.samples[0].joints[:, 0], real.joints[:, 0])
    np.testing.assert_array_equal(panel.state.clip.samples[1].joints, generated.joints)


def test_model_a_against_model_b(panel, tmp_path) -> None:
    copy = tmp_path / "copy.safetensors"
    shutil.copy(DEFAULT_MODELS[PERSONS], copy)
    shutil.copy(DEFAULT_MODELS[PERSONS].with_suffix(".json"), copy.with_suffix(".json"))
    panel.ask_model_path = lambda: str(copy)
    panel.set_mode(CompareMode.MODELS)
    box = panel.model_b_box
    box.setCurrentIndex(box.findData("__open__"))
    box.activated.emit(box.currentIndex())
    assert panel.sources["b"] == str(copy)
    panel.seed_spin.setValue(11)
    assert panel.refresh() and panel.errors == []
    left, right = panel.state.clip.samples
    np.testing.assert_array_equal(left.joints, right.joints)  # same weights, action and seed
    assert panel.view.scene.titles[1].startswith("B · copy.safetensors · seed 11")

    if 1 in DEFAULT_MODELS and DEFAULT_MODELS[1].exists():  # B must fit A: refused
        assert not panel.set_model("b", default_source(1))
        assert panel.errors and "1 person, A has 2" in panel.errors[-1][1]
        assert panel.sources["b"] == str(copy) and box.currentData() == str(copy)
        np.testing.assert_array_equal(panel.state.clip.samples[1].joints, right.joints)

        # Model A follows the lab's model until one is picked for A here.
        one = load_model(default_source(1))
        panel.main_state.set_model(one, default_source(1))
        assert panel.sources["a"] == default_source(1)
        items = [panel.action_list.item(r).text() for r in range(panel.action_list.count())]
        assert items == list(one.class_names) and panel.action in one.class_names


def test_window_exports_the_comparison(qtbot, main_state, tmp_path) -> None:
    requests = [VideoRequest(VideoSettings(160, 96), "gif"), VideoRequest(VideoSettings(160, 96))]
    paths = iter([str(tmp_path / "pair"), str(tmp_path / "cancelled.mp4")])
    errors = []
    window = MainWindow(
        main_state,
        settings=LabSettings(),
        ask_export_path=lambda fmt, suggested: next(paths),
        ask_video_options=lambda source, last: requests.pop(0),
        report_error=lambda title, text: errors.append((title, text)),
        threaded=False,
        manual_clock=True,
    )
    window.resize(900, 600)
    window.show()
    qtbot.waitExposed(window)
    assert window.compare_panel is None  # built on first use only
    window.compare_action.trigger()
    panel = window.compare_panel
    assert window.comparing and panel is not None and panel.state.clip is not None
    total = panel.state.num_frames

    written = window.export_video()
    assert written == tmp_path / "pair.gif" and errors == []
    with Image.open(written) as gif:
        assert gif.size == (160, 96) and gif.n_frames == total

    def cancel_at_three(done: int, _total: int) -> None:
        if done == 3:
            window.video_export.cancel()

    window.video_frame_hook = cancel_at_three
    assert window.export_video() is None
    assert not (tmp_path / "cancelled.mp4").exists() and errors == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pair.gif"]

    window.tabs.setCurrentIndex(0)  # back on the lab's view: its clip is exported
    assert window.video_source().motions == (window.state.clip.motion,)
    window.close()
    window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    assert not shiboken6.isValid(window)


def test_video_options_dialog(qtbot, walking) -> None:
    source = VideoSource((walking,), None, None, "side", 25.0, "walk")
    dialog = VideoExportDialog(source)
    qtbot.addWidget(dialog)
    request = dialog.request()
    assert request == VideoRequest(VideoSettings(640, 480, 25.0, "side", True), "mp4")
    assert not dialog.width_spin.isEnabled()
    dialog.size_box.setCurrentIndex(dialog.size_box.findData("1280x720"))
    assert dialog.request().settings.size == (1280, 720)
    dialog.size_box.setCurrentIndex(dialog.size_box.findData("custom"))
    assert dialog.width_spin.isEnabled()
    dialog.width_spin.setValue(300)
    dialog.format_box.setCurrentIndex(dialog.format_box.findData("gif"))
    dialog.camera_box.setCurrentText("top")
    request = dialog.request()
    assert request.settings.size == (300, 720) and request.format == "gif"
    assert request.settings.camera == "top"
    again = VideoExportDialog(source, request)  # opens on the last choices
    qtbot.addWidget(again)
    assert again.size_box.currentData() == "custom" and again.width_spin.value() == 300
    assert again.format_box.currentData() == "gif"


def test_suffixes() -> None:
    assert with_suffix("a/clip", "mp4").name == "clip.mp4"
    assert with_suffix("a/clip.gif", "mp4").name == "clip.mp4"
    assert with_suffix("a/my.take", "gif").name == "my.take.gif"


def test_decoded_mp4_of_the_lab_view(qtbot, main_state, tmp_path) -> None:
    window = MainWindow(
        main_state,
        settings=LabSettings(),
        ask_export_path=lambda fmt, suggested: str(tmp_path / "lab.mp4"),
        ask_video_options=lambda source, last: VideoRequest(VideoSettings(128, 96, fps=15)),
        report_error=lambda title, text: pytest.fail(f"{title}: {text}"),
        threaded=False,
        manual_clock=True,
    )
    window.show()
    qtbot.waitExposed(window)
    window.export_video_action.trigger()
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "lab.mp4"))
    meta = next(reader)
    assert meta["size"] == (128, 96) and meta["fps"] == pytest.approx(15.0)
    assert sum(1 for _ in reader) == window.state.num_frames
    window.close()
    window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)


def _tiny_cache(folder, persons: int, clips: dict[str, int], frames: int = 24):
    """A prepared cache of hand-made clips (actions → clip count); returns its motions by
    action, in the order written."""
    written: dict[str, list[np.ndarray]] = {}
    rng = np.random.default_rng(7)
    with CacheWriter(folder, dataset="test", name="tiny", skeleton=NTU25,
                     representation="limbs", persons=persons, fps=30.0) as writer:  # fmt: skip
        for action, count in clips.items():
            for i in range(count):
                base = real_clip(ACTION, PERSONS, i).joints[:persons, :frames]
                joints = (base + rng.normal(0, 0.01, base.shape)).astype(np.float32)
                written.setdefault(action, []).append(joints)
                writer.add(
                    CacheClip(
                        name=f"{action}-{i}",
                        split="train",
                        label=action,
                        data=joints,
                        joints=joints,
                        bone_lengths=np.ones((persons, NTU25.num_joints), np.float32),
                        origin=np.zeros(3, np.float32),
                    )
                )
        writer.commit()
    return written


def test_browse_a_prepared_cache_by_action(panel, tmp_path, sampler) -> None:
    written = _tiny_cache(tmp_path / "cache", PERSONS, {ACTION: 3, "handshake": 2})
    assert panel.dataset_box.currentData() == "synthetic"  # the default
    panel.ask_dataset_folder = lambda: str(tmp_path / "cache")
    box = panel.dataset_box
    box.setCurrentIndex(box.findData("__open__"))
    box.activated.emit(box.currentIndex())
    assert panel.errors == [] and panel.dataset is not None
    assert panel.dataset_spec == str(tmp_path / "cache")
    assert panel.settings.dataset_folder == str(tmp_path / "cache")
    assert "tiny:train" in panel.data_box.title()
    listed = [panel.action_list.item(i).text() for i in range(panel.action_list.count())]
    assert listed == sorted([ACTION, "handshake"])

    panel.set_action("handshake")
    assert panel.clip_spin.maximum() == 1  # two handshake clips
    panel.clip_spin.setValue(1)
    assert panel.refresh() and panel.errors == []
    real, generated = panel.state.clip.samples
    np.testing.assert_allclose(
        real.joints, centred(panel.dataset.clip("handshake", 1)).joints, atol=1e-6
    )
    np.testing.assert_allclose(
        panel.dataset.clip("handshake", 1).joints, written["handshake"][1], atol=1e-6
    )
    assert real.action == "handshake" and generated.action == "handshake"
    assert "handshake-1" in panel.view.scene.titles[0]

    panel.set_action(ACTION)
    assert panel.clip_spin.maximum() == 2
    # Back to the synthetic data set: the model's actions and 64 clips per action again.
    assert panel.set_dataset("synthetic") and panel.dataset is None
    assert panel.action_list.count() == len(sampler.class_names)
    assert panel.clip_spin.maximum() == 63
    assert panel.action == ACTION


def test_bad_cache_folders_are_reported(panel, tmp_path) -> None:
    (tmp_path / "plain").mkdir()
    assert not panel.set_dataset(str(tmp_path / "plain"))
    assert not panel.set_dataset(str(tmp_path / "missing"))
    _tiny_cache(tmp_path / "solo", 1, {"wave": 1})
    assert not panel.set_dataset(str(tmp_path / "solo"))
    titles = [title for title, _ in panel.errors]
    assert titles == ["Could not open the data set"] * 3
    assert "not a prepared cache" in panel.errors[0][1]
    assert "no such folder" in panel.errors[1][1]
    assert "1-person clips" in panel.errors[2][1]
    assert panel.dataset is None and panel.dataset_box.currentData() == "synthetic"
    assert panel.refresh()  # the synthetic data set still works


def test_the_pair_is_made_on_the_worker_and_stale_pairs_are_dropped(qtbot, main_state, sampler):
    threads: list[str] = []
    hook = sampler.generator.register_forward_pre_hook(
        lambda *_: threads.append(threading.current_thread().name)
    )
    panel = ComparePanel(main_state, LabSettings(), lambda *error: pytest.fail(str(error)),
                         manual_clock=True)  # fmt: skip
    try:
        assert panel.generator.threaded and panel.flush()
        delivered = []
        panel.generator.generated.connect(delivered.append)
        for seed in (1, 2, 3, 4, 5):  # faster than the worker: 1 runs, 5 replaces 2-4
            panel.seed_spin.setValue(seed)
            panel.generator.generate_now()
        assert panel.flush()
        assert [clip.samples[1].seed for clip in delivered] == [5]
        assert panel.generator.dropped == 1 and panel.state.clip is delivered[0]
        assert threads and threading.main_thread().name not in threads
        expected = sampler.serve(SampleRequest(ACTION, (5,)))[0]
        np.testing.assert_array_equal(panel.state.clip.samples[1].joints, centred(expected).joints)
    finally:
        hook.remove()
        panel.close_view()
        panel.close()
        panel.deleteLater()
        QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)


def test_both_tabs_sample_a_single_length_scale_model_with_its_length_scale(qtbot, tmp_path):
    """A model trained with one length-scale is sampled with it unless told otherwise, in
    the Generate tab and in the Compare tab alike (the default is the model's own)."""
    source = str(single_length_scale_model(tmp_path))
    model = load_model(source)
    state = AppState()
    state.set_model(model, source)
    state.set_action(ACTION)
    window = MainWindow(state, settings=LabSettings(), threaded=False, manual_clock=True,
                        report_error=lambda title, text: pytest.fail(f"{title}: {text}"))  # fmt: skip
    window.show()
    qtbot.waitExposed(window)
    try:
        (expected,) = model.serve(SampleRequest(ACTION, (0,), length_scales=SINGLE_LENGTH_SCALE))
        (spectrum,) = model.serve(
            SampleRequest(ACTION, (0,), length_scales=LengthScaleSpectrum.default(120))
        )
        assert not np.allclose(expected.joints, spectrum.joints, atol=1e-3)
        assert state.spectrum == LengthScaleSpectrum(SINGLE_LENGTH_SCALE, SINGLE_LENGTH_SCALE)
        np.testing.assert_array_equal(state.clip.samples[0].joints, expected.joints)
        panel = window.show_compare()
        np.testing.assert_array_equal(panel.state.clip.samples[1].joints, centred(expected).joints)
    finally:
        window.close()
        window.deleteLater()
        QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)


# --- readable labels, compatible models, baselines, nearest training clip ------------------


def test_the_labels_are_readable(panel) -> None:
    """No label of the controls is clipped: each gets the width its text needs."""
    assert set(panel.labels) == {"Mode", "Model A", "Model B", "Seed"}
    for name, label in panel.labels.items():
        assert label.text() == name
        assert label.isVisible() and label.width() >= label.sizeHint().width(), name
    for mode in CompareMode:
        panel.set_mode(mode)
        assert panel.mode_box.currentText() == MODE_NAMES[mode]
        # Both titles one length in one monospaced font: drawn at one size.
        assert panel.refresh() and panel.errors == []
        titles = panel.view.scene.titles
        assert len(titles[0]) == len(titles[1]) and titles[0].strip() and titles[1].strip()
        props = [actor.GetTextProperty() for actor in panel.view.scene.title_actors]
        assert {(p.GetFontFamilyAsString(), a.GetMaximumFontSize())
                for p, a in zip(props, panel.view.scene.title_actors, strict=True)} == {
            ("Courier", TITLE_FONT_PX)}  # fmt: skip


def test_model_b_lists_compatible_models_and_a_rejected_choice_restores_the_old(
    panel, tmp_path
) -> None:
    panel.set_mode(CompareMode.MODELS)
    assert panel.refresh()
    pair, titles = panel.state.clip, panel.view.scene.titles
    box = panel.model_b_box
    expected = {
        p: p == PERSONS for p in (1, 2, 3, 5) if p in DEFAULT_MODELS and DEFAULT_MODELS[p].exists()
    }
    for persons, usable in expected.items():
        index = box.findData(default_source(persons))
        assert box.model().item(index).isEnabled() == usable, persons
        tip = box.itemData(index, Qt.ItemDataRole.ToolTipRole)
        if not usable:
            s = "s" if persons != 1 else ""
            assert f"{persons} person{s}, A has {PERSONS}" in tip
    assert panel.model_a_box.model().item(panel.model_a_box.findData(default_source(1))).isEnabled()

    if 1 not in expected:
        return
    # A 1-person model file chosen through Open…: refused, the box and the view keep B.
    solo = tmp_path / "solo.safetensors"
    shutil.copy(DEFAULT_MODELS[1], solo)
    shutil.copy(DEFAULT_MODELS[1].with_suffix(".json"), solo.with_suffix(".json"))
    panel.ask_model_path = lambda: str(solo)
    box.setCurrentIndex(box.findData("__open__"))
    box.activated.emit(box.currentIndex())
    assert panel.errors == [
        ("Model B cannot be compared with model A",
         "solo.safetensors: 1 person, A has 2 (Default · 2 persons)")
    ]  # fmt: skip
    assert panel.sources["b"] == default_source(PERSONS)
    assert box.currentData() == default_source(PERSONS)
    panel.flush()
    assert panel.state.clip is pair and panel.view.scene.titles == titles


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> str:
    return str(baseline_model(tmp_path_factory, "actor", persons=PERSONS))


def test_a_baseline_model_in_compare(panel, baseline) -> None:
    """An ACTOR model (trained for 2 iterations) as model B and as model A, through the same
    controls as any model."""
    panel.ask_model_path = lambda: baseline
    panel.set_mode(CompareMode.MODELS)
    box = panel.model_b_box
    box.setCurrentIndex(box.findData("__open__"))
    box.activated.emit(box.currentIndex())
    assert panel.errors == [] and panel.sources["b"] == baseline
    assert box.currentText() == display_name(baseline) and box.currentText().endswith("· ACTOR")
    assert baseline in panel.settings.recent_models  # offered by the lab's model chooser too
    panel.seed_spin.setValue(4)
    assert panel.refresh() and panel.errors == []
    model = load_model(baseline)
    (expected,) = model.serve(SampleRequest(ACTION, (4,)))
    np.testing.assert_allclose(panel.state.clip.samples[1].joints, centred(expected).joints,
                               atol=1e-5)  # fmt: skip
    assert panel.view.scene.titles[1].startswith("B · ") and "ACTOR" in panel.view.scene.titles[1]

    assert panel.set_model("a", baseline)  # and as model A, against a real clip
    panel.set_mode(CompareMode.REAL)
    assert panel.refresh() and panel.errors == []
    np.testing.assert_allclose(panel.state.clip.samples[1].joints, centred(expected).joints,
                               atol=1e-5)  # fmt: skip


def test_nearest_training_clip_is_shown_with_core_memorisations_distance(panel, sampler) -> None:
    panel.set_mode(CompareMode.NEAREST)
    panel.seed_spin.setValue(2)
    assert panel.refresh() and panel.errors == []
    found = panel.nearest
    (generated,) = sampler.serve(SampleRequest(ACTION, (2,)))
    clips = [real_clip(ACTION, PERSONS, i).joints for i in range(SYNTHETIC_CLIPS_PER_ACTION)]
    label = sampler.action_index(ACTION)
    (distance,) = nearest_training_distances(
        [generated.joints], [label], clips, [label] * len(clips), generated.skeleton
    )
    assert found.distance == distance
    assert f"{distance:.3f} m" in panel.info_label.text()
    assert f"{distance:.3f} m" in panel.view.scene.titles[0]
    # The left side is that clip's window, aligned as the distance aligns it and placed in
    # the sample's frame: the mean distance between the two sides is the distance.
    real, shown = panel.state.clip.samples
    np.testing.assert_array_equal(shown.joints, generated.joints)
    error = np.linalg.norm(real.joints - generated.joints, axis=-1).mean()
    assert error == pytest.approx(distance, rel=1e-4)
    window = clips[found.index][:, found.start : found.start + generated.num_frames]
    skeleton = generated.skeleton
    np.testing.assert_allclose(canonical(real.joints[list(found.order)], skeleton),
                               canonical(window, skeleton), atol=1e-4)  # fmt: skip
