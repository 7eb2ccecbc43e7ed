"""The lab window: every control changes what is drawn; playback, grid, interpolation,
export, errors and settings, driven through the widgets.

Windows sample on the GUI thread (``threaded=False``) and use a manual playback clock, so
each step is deterministic: change a control, ``generator.flush()``, look at the meshes.
Errors are recorded instead of shown; settings go to an INI file under ``tmp_path``.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass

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
from viewers.skeleton_scene import GHOST_STEPS

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]


def _has_gl_display() -> bool:
    """Qt's offscreen platform cannot host the QOpenGLWidget viewport (it stays blank)."""
    return QGuiApplication.platformName() not in ("offscreen", "minimal")


@pytest.fixture(scope="module")
def samplers():
    """Default models by person count, loaded once for the module."""
    return {}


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
    assert window.timing_label.text().startswith("sampled in ")  # ", drawn in … ms"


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


# --- every control changes what is drawn: the scene and its pixels ------------------------

MIN_CHANGED = 0.002  # the fraction of viewport pixels a visible change alters, at least


@dataclass(frozen=True)
class Drawing:
    """What the viewport shows: joints, camera, visible trails and ghosts, caption, pixels."""

    joints: np.ndarray
    camera: tuple[float, ...]
    extras: int
    caption: str
    pixels: np.ndarray | None  # None where the viewport cannot draw (Qt's offscreen platform)


def screenshot(window: MainWindow) -> np.ndarray | None:
    return window.viewport.plotter.screenshot(return_img=True) if _has_gl_display() else None


def drawing(window: MainWindow) -> Drawing:
    scene = window.viewport.scene
    extras = sum(bool(a.GetVisibility()) for p in scene.persons for a in p.actors[2:])
    return Drawing(
        points(window),
        tuple(scene.plotter.camera.position),
        extras,
        scene.caption.input,
        screenshot(window),
    )


def changed_pixels(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.any(a != b, axis=-1).mean())


def differs(attribute: str, before: Drawing, after: Drawing) -> bool:
    a, b = getattr(before, attribute), getattr(after, attribute)
    if isinstance(a, np.ndarray):
        return a.shape != b.shape or not np.allclose(a, b, atol=1e-4)
    return a != b


def pick(box, data) -> None:
    """Choose the item of ``data`` in a combo box as a user does (``activated`` fires)."""
    box.setCurrentIndex(box.findData(data))
    box.activated.emit(box.currentIndex())


def pick_action(row: int) -> Callable[[MainWindow], None]:
    return lambda window: window.generation_panel.action_list.setCurrentRow(row)


def panel_set(**values) -> Callable[[MainWindow], None]:
    """Set generation panel widgets by name, as a user does: ``panel_set(seed_spin=5)``;
    a bool checks a checkable box, anything else is ``setValue``."""

    def apply(window: MainWindow) -> None:
        for name, value in values.items():
            widget = getattr(window.generation_panel, name)
            widget.setChecked(value) if isinstance(value, bool) else widget.setValue(value)

    return apply


def click(name: str, panel: str = "playback_bar") -> Callable[[MainWindow], None]:
    return lambda window: getattr(getattr(window, panel), name).click()


def camera(preset: str) -> Callable[[MainWindow], None]:
    return lambda window: window.playback_bar.camera_box.setCurrentText(preset)


def frame(i: int) -> Callable[[MainWindow], None]:
    return lambda window: window.state.set_frame(i)


def roots_seen_from_above(window: MainWindow) -> None:
    """The last frame of the (action, seed 0–3) whose roots cover the most ground, seen from
    the top: trails and ghosts show (which one that is depends on the shipped model)."""
    sampler = window.state.sampler

    def ground_covered(choice: tuple[int, int]) -> float:
        roots = sampler.sample(*choice).joints[:, :, 0][..., [0, 2]]  # (P, T, 2): x, z
        return float(np.ptp(roots, axis=1).max(axis=-1).sum())

    choices = [(a, seed) for a in range(len(sampler.class_names)) for seed in range(4)]
    action, seed = max(choices, key=ground_covered)
    panel_set(seed_spin=seed)(window)
    pick_action(action)(window)
    settle(window)
    camera("top")(window)
    window.state.set_frame(window.state.clip.motion.joints.shape[1] - 1)


@dataclass(frozen=True)
class Control:
    """One generation or view control: ``change`` moves it (after ``setup``), ``state``
    says the state and scene took it, ``scene`` names what of the `Drawing` must differ
    (None: the drawing stays, pixel for pixel), ``undo`` puts the control back (the
    pixels come back exactly)."""

    name: str
    change: Callable[[MainWindow], object]
    state: Callable[[MainWindow], bool]
    scene: tuple[str, ...] | None = ("joints",)
    setup: Callable[[MainWindow], object] | None = None
    undo: Callable[[MainWindow], object] | None = None


def _trail_is_the_root_path(window: MainWindow) -> bool:
    scene, i = window.viewport.scene, window.state.frame
    path = window.state.clip.motion.joints[:, : i + 1, 0]
    return scene.trails and all(
        np.allclose(person.trail.points, path[p]) for p, person in enumerate(scene.persons)
    )


def _ghosts_are_earlier_poses(window: MainWindow) -> bool:
    scene, i = window.viewport.scene, window.state.frame
    joints = window.state.clip.motion.joints
    return scene.ghost and all(
        np.allclose(ghost.points, joints[p, i - k])
        for p, person in enumerate(scene.persons)
        for k, ghost in zip(GHOST_STEPS, person.ghosts, strict=True)
    )


STEP_SCENE = ("joints", "caption")
CONTROLS = (
    Control("action", pick_action(3), lambda w: w.state.action == "hug", undo=pick_action(0)),
    Control("persons", lambda w: pick(w.generation_panel.persons_box, 1),
            lambda w: w.state.persons == 1 and len(w.viewport.scene.persons) == 1,
            undo=lambda w: pick(w.generation_panel.persons_box, 2)),
    Control("model", lambda w: pick(w.generation_panel.model_box, default_source(1)),
            lambda w: w.state.model_source == default_source(1) and w.state.action == "walk",
            undo=lambda w: pick(w.generation_panel.model_box, default_source(2))),
    Control("seed", panel_set(seed_spin=5), lambda w: w.state.seed == 5,
            undo=panel_set(seed_spin=0)),
    Control("new seed", click("new_seed_button", "generation_panel"),
            lambda w: w.state.seed != 0 and w.generation_panel.seed_spin.value() == w.state.seed,
            undo=panel_set(seed_spin=0)),
    Control("spectrum minimum", panel_set(min_spin=10.0),
            lambda w: w.state.spectrum.minimum == 10.0,
            setup=panel_set(min_spin=2.0), undo=panel_set(min_spin=2.0)),
    Control("spectrum maximum", panel_set(max_spin=5.0),
            lambda w: w.state.spectrum.maximum == 5.0, undo=panel_set(max_spin=100.0)),
    Control("multiplier", panel_set(multiplier_spin=3.0),
            lambda w: w.state.spectrum.multiplier == 3.0, undo=panel_set(multiplier_spin=1.0)),
    Control("reset length-scales", click("reset_spectrum_button", "generation_panel"),
            lambda w: w.state.spectrum == w.state.default_spectrum,
            setup=panel_set(min_spin=4.0, multiplier_spin=2.5)),
    Control("frames", panel_set(frames_spin=20),  # frame 51 is gone: the last one shows
            lambda w: w.viewport.scene.num_frames == 20 and w.state.frame == 19
            and w.playback_bar.slider.maximum() == 19, scene=STEP_SCENE, setup=frame(50)),
    Control("grid on", panel_set(grid_spin=3), lambda w: len(w.viewport.scene.persons) == 6,
            undo=panel_set(grid_spin=1)),
    Control("grid k", panel_set(grid_spin=3), lambda w: len(w.viewport.scene.persons) == 6,
            setup=panel_set(grid_spin=2), undo=panel_set(grid_spin=2)),
    Control("grid off", panel_set(grid_spin=1), lambda w: len(w.viewport.scene.persons) == 2,
            setup=panel_set(grid_spin=3), undo=panel_set(grid_spin=3)),
    Control("interpolation on", panel_set(interpolation_box=True),
            lambda w: w.state.interpolate, setup=panel_set(seed_b_spin=7, blend_slider=0.5),
            undo=panel_set(interpolation_box=False)),
    Control("interpolation slider", panel_set(blend_slider=0.5), lambda w: w.state.blend == 0.5,
            setup=panel_set(interpolation_box=True, seed_b_spin=7),
            undo=panel_set(blend_slider=0.0)),
    Control("seed B", panel_set(seed_b_spin=9), lambda w: w.state.seed_b == 9,
            setup=panel_set(interpolation_box=True, seed_b_spin=7, blend_slider=1.0),
            undo=panel_set(seed_b_spin=7)),
    Control("step forward", click("forward_button"), lambda w: w.state.frame == 11,
            scene=STEP_SCENE, setup=frame(10), undo=click("back_button")),
    Control("step back", click("back_button"), lambda w: w.state.frame == 9,
            scene=STEP_SCENE, setup=frame(10), undo=click("forward_button")),
    Control("last frame", click("last_button"),
            lambda w: w.state.frame == w.state.num_frames - 1, scene=STEP_SCENE,
            undo=click("first_button")),
    Control("scrub", lambda w: w.playback_bar.slider.setValue(30),
            lambda w: w.state.frame == w.viewport.scene.frame == 30, scene=STEP_SCENE,
            undo=lambda w: w.playback_bar.slider.setValue(0)),
    Control("play", lambda w: (click("play_button")(w), w.clock.advance(1000 * 12 / w.state.fps)),
            lambda w: w.state.playing and w.state.frame == 12, scene=STEP_SCENE),
    Control("speed", lambda w: w.playback_bar.speed_spin.setValue(2.0),
            lambda w: w.state.speed == 2.0, scene=None),
    Control("loop mode", lambda w: w.playback_bar.loop_box.setCurrentIndex(2),
            lambda w: w.state.loop_mode == LoopMode.PING_PONG, scene=None),
    *(
        Control(f"camera {preset}", camera(preset),
                lambda w, p=preset: w.viewport.scene.camera_preset == p, scene=("camera",),
                undo=camera("front"))
        for preset in ("side", "top", "follow")
    ),
    Control("trails", lambda w: w.trails_action.trigger(), _trail_is_the_root_path,
            scene=("extras",), setup=roots_seen_from_above,
            undo=lambda w: w.trails_action.trigger()),
    Control("ghost", lambda w: w.ghost_action.trigger(), _ghosts_are_earlier_poses,
            scene=("extras",), setup=roots_seen_from_above,
            undo=lambda w: w.ghost_action.trigger()),
)  # fmt: skip


@pytest.mark.parametrize("control", CONTROLS, ids=lambda c: c.name)
def test_each_control_changes_the_scene_and_its_pixels(lab, control: Control) -> None:
    window = lab(2)
    if control.setup is not None:
        control.setup(window)
    settle(window)
    before = drawing(window)
    pixels = before.pixels is not None
    if pixels:  # figures are drawn, and drawing again gives the same pixels
        assert before.pixels.std() > 0
        assert changed_pixels(before.pixels, screenshot(window)) == 0.0

    control.change(window)
    settle(window)
    after = drawing(window)
    assert control.state(window), control.name
    # The scene draws the state's clip at the state's frame.
    np.testing.assert_array_equal(
        after.joints, window.state.clip.motion.joints[:, window.state.frame]
    )
    if control.scene is None:  # timing only: nothing drawn changes
        assert not any(differs(a, before, after) for a in ("joints", "camera", "extras"))
    for attribute in control.scene or ():
        assert differs(attribute, before, after), attribute
    if pixels:
        changed = changed_pixels(before.pixels, after.pixels)
        if control.scene is None:
            assert changed == 0.0, f"{changed:.3%} of the pixels changed"
        else:
            assert changed > MIN_CHANGED, f"only {changed:.3%} of the pixels changed"

    if control.undo is not None:  # the control back where it was: the same drawing
        control.undo(window)
        settle(window)
        back = drawing(window)
        np.testing.assert_allclose(back.joints, before.joints, atol=1e-6)
        assert back.camera == before.camera and back.caption == before.caption
        if pixels:
            undone = changed_pixels(before.pixels, back.pixels)
            assert undone == 0.0, f"{undone:.3%} of the pixels differ after the undo"
    assert window.errors == []
    if not pixels:
        pytest.skip("the GL viewport stays blank on Qt's offscreen platform: state only")


def test_a_closed_window_with_the_default_error_reporter_is_freed(tmp_path) -> None:
    """The default reporter (message boxes over the window) must not keep the window, and
    with it its VTK objects, alive once it is closed."""
    import gc
    import weakref

    window = MainWindow(
        AppState(), settings=LabSettings(ini_settings(tmp_path / "lab.ini")), threaded=False,
        manual_clock=True,
    )  # fmt: skip
    alive = weakref.ref(window)
    window.close()
    window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    del window
    gc.collect()
    assert alive() is None
