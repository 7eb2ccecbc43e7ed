"""The lab window: every control changes what is drawn; playback, grid, interpolation,
export, errors and settings, driven through the widgets.

Windows sample on the GUI thread (``threaded=False``) and use a manual playback clock, so
each step is deterministic: change a control, ``generator.flush()``, look at the meshes.
Errors are recorded instead of shown; settings go to an INI file under ``tmp_path``.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import shiboken6
from PySide6.QtCore import QCoreApplication, QEvent, Qt
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QApplication

from app.main_window import SHORTCUTS, MainWindow
from app.models import default_source, load_model
from app.settings import LabSettings, ini_settings
from app.state import AppState, LoopMode
from core.motion import Motion
from core.sampling import DEFAULT_MODELS

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]


def _has_gl_display() -> bool:
    """Qt's offscreen platform cannot host the QOpenGLWidget viewport (it stays blank)."""
    return QGuiApplication.platformName() not in ("offscreen", "minimal")


@pytest.fixture(scope="module")
def samplers():
    """Default models by person count, loaded once for the module."""
    return {}


@pytest.fixture(autouse=True)
def no_window_outlives_its_test(qapp):
    yield
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    left = [w for w in QApplication.topLevelWidgets() if isinstance(w, MainWindow)]
    assert not left, f"{len(left)} MainWindow(s) leaked"


@pytest.fixture
def lab(qtbot, tmp_path, samplers):
    """``lab(persons=2, **window_options)`` opens a window on a default model; closed and
    deleted (and checked to be deleted) at the end of the test."""
    opened: list[MainWindow] = []

    def open_window(
        persons: int = 2, settings_file: str = "lab.ini", size=(900, 640), **options
    ) -> MainWindow:
        if persons not in samplers:
            samplers[persons] = load_model(default_source(persons))
        state = AppState()
        state.set_model(samplers[persons], default_source(persons))
        errors: list[tuple[str, str]] = []
        options.setdefault("report_error", lambda title, text: errors.append((title, text)))
        window = MainWindow(
            state,
            settings=LabSettings(ini_settings(tmp_path / settings_file)),
            threaded=False,
            manual_clock=True,
            **options,
        )
        window.errors = errors
        if size is not None:
            window.resize(*size)
        window.show()
        qtbot.waitExposed(window)
        opened.append(window)
        return window

    yield open_window
    for window in opened:
        window.close()
        assert not window.generator.busy and not window.clock.running
        window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    assert not any(shiboken6.isValid(w) for w in opened), "a window was not deleted"


def points(window: MainWindow) -> np.ndarray:
    """The joint points of every person mesh now on screen, ``(P, J, 3)``."""
    return np.stack([np.asarray(p.joints.points) for p in window.viewport.scene.persons])


def settle(window: MainWindow) -> None:
    assert window.generator.flush()


def test_opens_on_a_clip_of_the_state(lab) -> None:
    window = lab(2)
    state, scene = window.state, window.viewport.scene
    assert scene is not None and len(scene.persons) == 2
    expected = state.sampler.sample(state.action, seed=0).joints[:, 0]
    np.testing.assert_allclose(points(window), expected, atol=1e-5)
    assert "Default · 2 persons" in window.model_label.text()
    assert window.seed_label.text() == "seed 0"
    assert window.timing_label.text().startswith("generated in ")


def test_action_seed_and_length_scales_change_the_drawing(lab) -> None:
    window = lab(2)
    panel, state = window.generation_panel, window.state
    first = points(window)
    actors = dict(window.viewport.plotter.renderer.actors)

    panel.action_filter.setText("hu")  # "hug" only
    visible = [panel.action_list.item(r) for r in range(panel.action_list.count())]
    visible = [i.text() for i in visible if not i.isHidden()]
    assert visible == ["hug"]
    panel.action_filter.returnPressed.emit()
    settle(window)
    assert state.action == "hug"
    assert not np.allclose(points(window), first)
    panel.action_filter.clear()
    panel.action_list.setCurrentRow(0)
    settle(window)
    np.testing.assert_array_equal(points(window), first)  # same action and seed: same points

    panel.seed_spin.setValue(5)
    settle(window)
    assert state.seed == 5 and not np.allclose(points(window), first)
    panel.seed_spin.setValue(0)
    settle(window)
    np.testing.assert_array_equal(points(window), first)
    panel.new_seed_button.click()
    settle(window)
    assert state.seed != 0 and panel.seed_spin.value() == state.seed
    panel.seed_spin.setValue(0)

    panel.multiplier_spin.setValue(3.0)
    settle(window)
    assert state.spectrum.multiplier == 3.0 and not np.allclose(points(window), first)
    curve_y = panel.spectrum_curve.getData()[1]
    np.testing.assert_allclose(curve_y, state.spectrum.values(len(curve_y)))
    panel.reset_spectrum_button.click()
    settle(window)
    assert state.spectrum == state.default_spectrum
    np.testing.assert_array_equal(points(window), first)

    # Live resampling never rebuilt an actor.
    assert window.viewport.plotter.renderer.actors == actors and window.viewport.rebuilt == 1
    assert window.errors == []


def test_frames_and_persons(lab) -> None:
    window = lab(2)
    panel, state = window.generation_panel, window.state
    panel.frames_spin.setValue(20)
    settle(window)
    assert window.viewport.scene.num_frames == 20 and window.playback_bar.slider.maximum() == 19
    assert panel.frames_spin.maximum() == state.sampler.config.frames

    if 1 not in [panel.persons_box.itemData(i) for i in range(panel.persons_box.count())]:
        pytest.skip("no default model for 1 person")
    panel.persons_box.setCurrentIndex(panel.persons_box.findData(1))
    panel.persons_box.activated.emit(panel.persons_box.currentIndex())
    settle(window)
    assert state.sampler.persons == 1 and state.model_source == default_source(1)
    assert len(window.viewport.scene.persons) == 1
    assert panel.model_box.currentData() == default_source(1)
    assert state.action in state.sampler.class_names
    assert window.viewport.scene.num_frames == 20  # the chosen length is kept


def test_grid_shows_k_samples_of_p_persons(lab) -> None:
    window = lab(2)
    panel, state = window.generation_panel, window.state
    panel.grid_spin.setValue(3)
    settle(window)
    assert len(window.viewport.scene.persons) == 3 * 2
    assert [m.seed for m in state.clip.samples] == [0, 1, 2]
    assert window.seed_label.text() == "seed 0…2"
    single = state.sampler.sample(state.action, seed=1).joints[:, 0]
    shift = points(window)[2:4] - single
    np.testing.assert_allclose(shift[..., 1:], 0.0, atol=1e-5)  # sample 1 only moved along x
    np.testing.assert_allclose(shift[..., 0], shift[0, 0, 0], atol=1e-5)


def test_interpolation_ends_equal_the_two_seeds(lab) -> None:
    window = lab(2)
    panel, state = window.generation_panel, window.state
    sample_a = state.sampler.sample(state.action, seed=0).joints[:, 0]
    sample_b = state.sampler.sample(state.action, seed=7).joints[:, 0]
    panel.interpolation_box.setChecked(True)
    panel.seed_b_spin.setValue(7)
    panel.blend_slider.setValue(0.0)
    settle(window)
    np.testing.assert_allclose(points(window), sample_a, atol=1e-5)
    panel.blend_slider.setValue(1.0)
    settle(window)
    assert state.blend == 1.0
    np.testing.assert_allclose(points(window), sample_b, atol=1e-5)
    panel.blend_slider.setValue(0.5)
    settle(window)
    assert not np.allclose(points(window), sample_a, atol=1e-3)
    assert not np.allclose(points(window), sample_b, atol=1e-3)


def test_playback_controls_speed_and_loop_modes(lab) -> None:
    window = lab(1)
    bar, state, clock = window.playback_bar, window.state, window.clock
    fps, frames = state.fps, state.num_frames
    bar.play_button.click()
    assert state.playing and bar.play_button.text() == "Pause"
    clock.advance(1000 * 4 / fps)
    assert state.frame == 4 and window.viewport.scene.frame == 4
    assert bar.frame_label.text().strip() == f"5/{frames}"
    np.testing.assert_array_equal(points(window), state.clip.motion.joints[:, 4])
    bar.speed_spin.setValue(2.0)
    clock.advance(1000 * 3 / fps)
    assert state.frame == 10

    bar.slider.setValue(frames - 2)  # scrub
    assert state.frame == frames - 2 and window.viewport.scene.frame == frames - 2
    bar.loop_box.setCurrentIndex(bar.loop_box.findData(LoopMode.ONCE.value))
    clock.advance(1000.0)
    assert state.frame == frames - 1 and not state.playing
    assert bar.play_button.text() == "Play"

    bar.back_button.click()
    assert state.frame == frames - 2
    bar.first_button.click()
    assert state.frame == 0
    bar.last_button.click()
    assert state.frame == frames - 1


def test_keyboard_shortcuts_and_their_help(qtbot, lab) -> None:
    window = lab(1)
    state = window.state
    window.activateWindow()
    window.viewport.setFocus()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is window, timeout=3000)
    qtbot.keyClick(window.viewport, Qt.Key.Key_Space)
    assert state.playing
    qtbot.keyClick(window.viewport, Qt.Key.Key_Space)
    assert not state.playing
    qtbot.keyClick(window.viewport, Qt.Key.Key_Right)
    qtbot.keyClick(window.viewport, Qt.Key.Key_Right)
    qtbot.keyClick(window.viewport, Qt.Key.Key_Left)
    assert state.frame == 1
    qtbot.keyClick(window.viewport, Qt.Key.Key_End)
    assert state.frame == state.num_frames - 1
    qtbot.keyClick(window.viewport, Qt.Key.Key_Home)
    assert state.frame == 0

    window.shortcuts_help_action.trigger()
    dialog = window.shortcuts_dialog
    assert dialog.isVisible()
    rows = [(dialog.table.item(r, 0).text(), dialog.table.item(r, 1).text()) for r in range(5)]
    assert rows == [(key, text) for key, text, _ in SHORTCUTS]
    for key, _, name in SHORTCUTS:
        assert window.shortcut_actions[name].shortcut().toString() == key


def test_export_npz_of_one_and_of_a_grid(lab, tmp_path) -> None:
    chosen = []

    def ask(fmt: str, suggested: str) -> str:
        chosen.append(suggested)
        return str(tmp_path / "out" / f"clip.{fmt}")

    (tmp_path / "out").mkdir()
    window = lab(2, ask_export_path=ask)
    window.export_npz_action.trigger()
    back = Motion.load_npz(tmp_path / "out" / "clip.npz")
    np.testing.assert_array_equal(back.joints, window.state.clip.samples[0].joints)
    assert back.seed == 0 and back.action == window.state.action
    assert chosen[0].endswith(f"{window.state.action}-seed0.npz")
    assert window.settings.export_folder == str(tmp_path / "out")

    window.generation_panel.grid_spin.setValue(2)
    settle(window)
    window.export_npz_action.trigger()
    for seed in (0, 1):
        back = Motion.load_npz(tmp_path / "out" / f"clip-seed{seed}.npz")
        np.testing.assert_array_equal(back.joints, window.state.clip.samples[seed].joints)
    assert window.errors == []


def test_failed_export_is_reported_and_bvh_follows_the_writer(lab, tmp_path) -> None:
    window = lab(1, ask_export_path=lambda fmt, _: str(tmp_path / "missing" / f"x.{fmt}"))
    window.export_current("npz")
    assert window.errors and window.errors[0][0] == "Export failed"
    assert "missing" in window.errors[0][1]
    action = window.export_bvh_action
    if window._bvh_writer is None:
        assert not action.isEnabled() and "not available" in action.toolTip()
    else:
        assert action.isEnabled()
        (tmp_path / "missing").mkdir()
        written = window.export_current("bvh")
        assert written and all(p.exists() and p.suffix == ".bvh" for p in written)


def test_a_bad_checkpoint_is_reported_and_the_model_stays(lab, tmp_path) -> None:
    bad = tmp_path / "broken.safetensors"
    bad.write_bytes(b"\x00garbage")
    window = lab(2, ask_model_path=lambda: str(bad))
    before, shown = window.state.sampler, points(window)
    window.open_model_action.trigger()
    settle(window)
    assert len(window.errors) == 1
    title, text = window.errors[0]
    assert title == "Could not load the model" and "broken.safetensors" in text
    assert window.state.sampler is before and window.state.model_source == default_source(2)
    assert window.generation_panel.model_box.currentData() == default_source(2)
    np.testing.assert_array_equal(points(window), shown)
    assert window.settings.recent_models == []


def test_a_model_file_opens_and_becomes_recent(lab, tmp_path) -> None:
    source = DEFAULT_MODELS[1]
    copy = tmp_path / "mine.safetensors"
    shutil.copy(source, copy)
    shutil.copy(source.with_suffix(".json"), copy.with_suffix(".json"))
    window = lab(2, ask_model_path=lambda: str(copy))
    box = window.generation_panel.model_box
    box.setCurrentIndex(box.findData("__open__"))
    box.activated.emit(box.currentIndex())
    settle(window)
    assert window.errors == []
    assert window.state.model_source == str(copy) and window.state.persons == 1
    assert len(window.viewport.scene.persons) == 1
    assert window.settings.recent_models == [str(copy)]
    assert box.currentData() == str(copy) and "mine.safetensors" in window.model_label.text()
    assert "synthetic-1p" in window.generation_panel.model_info.text()


def test_invalid_length_scales_are_reported_and_reverted(lab) -> None:
    window = lab(1)
    panel, state = window.generation_panel, window.state
    before = state.spectrum
    panel.min_spin.setValue(500.0)  # above the maximum (100)
    settle(window)
    assert window.errors and window.errors[0][0] == "Invalid length-scales"
    assert "below the minimum" in window.errors[0][1]
    assert state.spectrum == before and panel.min_spin.value() == pytest.approx(
        before.minimum, abs=1e-3
    )


def test_settings_persist_between_windows(qtbot, lab) -> None:
    window = lab(2, settings_file="persist.ini")
    window.generation_panel.action_list.setCurrentRow(2)
    window.resize(1100, 720)
    qtbot.waitUntil(lambda: window.width() == 1100)
    action, size = window.state.action, window.size()
    window.close()
    again = lab(2, settings_file="persist.ini", size=None)
    assert again.settings.action == action and again.settings.persons == 2
    assert again.settings.model_source == default_source(2)
    assert again.settings.window_geometry() is not None
    screen = again.screen().availableGeometry()
    if screen.width() >= size.width() and screen.height() >= size.height():
        assert again.size() == size  # the geometry came back (Qt shrinks it to fit a screen)


def test_new_seed_redraws_pixels(lab) -> None:
    window = lab(2)
    if not _has_gl_display():
        pytest.skip("the GL viewport stays blank on Qt's offscreen platform")
    before = window.viewport.plotter.screenshot(return_img=True)
    window.generation_panel.seed_spin.setValue(11)
    settle(window)
    after = window.viewport.plotter.screenshot(return_img=True)
    assert np.any(before != after, axis=-1).mean() > 0.002
