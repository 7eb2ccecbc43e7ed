"""`SkeletonScene` viewport options: root trails and a fading ghost of earlier frames."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from viewers.skeleton_scene import GHOST_OPACITIES, GHOST_STEPS, SkeletonScene

pytestmark = pytest.mark.gui


def test_trail_points_are_the_roots_so_far(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking, trails=True)
    actors = dict(plotter.renderer.actors)
    assert len(actors) == 3 * walking.num_persons + 3  # bones, joints, trail per person; legend
    meshes = [person.trail for person in scene.persons]
    for i in (0, 1, 7, walking.num_frames - 1, 3):
        scene.set_frame(i)
        assert plotter.renderer.actors == actors
        for p, person in enumerate(scene.persons):
            assert person.trail is meshes[p]  # updated in place, never replaced
            np.testing.assert_allclose(person.trail.points, walking.joints[p, : i + 1, 0])
            if i >= 1:
                assert person.trail.n_lines == 1
                assert person.trail.lines[0] == i + 1  # one polyline through every point


def test_ghosts_hold_earlier_poses(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    scene.set_ghost(True)
    actors = dict(plotter.renderer.actors)
    assert len(actors) == (2 + len(GHOST_STEPS)) * walking.num_persons + 3  # legend too
    for i in (0, 4, max(GHOST_STEPS), 20, walking.num_frames - 1):
        scene.set_frame(i)
        assert plotter.renderer.actors == actors
        for p, person in enumerate(scene.persons):
            for k, mesh, actor, opacity in zip(
                GHOST_STEPS, person.ghosts, person.ghost_actors, GHOST_OPACITIES, strict=True
            ):
                assert actor.prop.opacity == pytest.approx(opacity)
                assert bool(actor.GetVisibility()) == (i - k >= 0)
                if i - k >= 0:
                    np.testing.assert_array_equal(mesh.points, walking.joints[p, i - k])
    assert list(GHOST_OPACITIES) == sorted(GHOST_OPACITIES, reverse=True)  # older is fainter


def test_toggling_hides_and_shows_without_new_actors(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    assert len(plotter.renderer.actors) == 2 * walking.num_persons + 3  # nothing extra
    scene.set_trails(True)
    scene.set_ghost(True)
    scene.set_frame(12)
    actors = dict(plotter.renderer.actors)
    with_options = plotter.screenshot(return_img=True)

    scene.set_trails(False)
    scene.set_ghost(False)
    assert plotter.renderer.actors == actors
    for person in scene.persons:
        assert not person.trail_actor.GetVisibility()
        assert not any(a.GetVisibility() for a in person.ghost_actors)
    scene.set_frame(20)  # hidden extras are not updated, nor shown
    assert not any(a.GetVisibility() for p in scene.persons for a in p.ghost_actors)
    scene.set_frame(12)
    without = plotter.screenshot(return_img=True)
    assert np.any(with_options != without, axis=-1).mean() > 0.001

    scene.set_trails(True)
    scene.set_ghost(True)
    assert plotter.renderer.actors == actors
    for p, person in enumerate(scene.persons):
        assert person.trail_actor.GetVisibility()
        assert all(a.GetVisibility() for a in person.ghost_actors)
        np.testing.assert_allclose(person.trail.points, walking.joints[p, :13, 0])
    np.testing.assert_array_equal(plotter.screenshot(return_img=True), with_options)


def test_options_survive_a_new_clip(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking, trails=True, ghost=True)
    actors = dict(plotter.renderer.actors)
    moved = type(walking)(walking.joints + np.float32(0.5), walking.skeleton, fps=walking.fps)
    assert scene.set_motion(moved, frame=10)
    assert plotter.renderer.actors == actors
    for p, person in enumerate(scene.persons):
        np.testing.assert_allclose(person.trail.points, moved.joints[p, :11, 0])
        np.testing.assert_array_equal(person.ghosts[0].points, moved.joints[p, 10 - GHOST_STEPS[0]])
    one = type(walking)(walking.joints[:1], walking.skeleton, fps=walking.fps)
    assert not scene.set_motion(one)  # other layout: persons rebuilt, options kept
    assert len(plotter.renderer.actors) == (3 + len(GHOST_STEPS)) * 1 + 2
    assert scene.persons[0].trail_actor.GetVisibility()


def test_lazy_extras_land_in_their_own_subplot(walking) -> None:
    from viewers.side_by_side import SideBySideScene

    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=(480, 240))
    try:
        pair = SideBySideScene(plotter, [walking, walking])
        left, right = plotter.renderers[0], plotter.renderers[1]
        counts = (len(left.actors), len(right.actors))
        plotter.subplot(0, 1)
        pair.scenes[0].set_trails(True)
        assert len(left.actors) == counts[0] + walking.num_persons
        assert len(right.actors) == counts[1]
        assert plotter.renderers.active_index == 1  # the active subplot is left as it was
    finally:
        plotter.close()


def test_view_menu_toggles_both_tabs_and_is_remembered(qtbot, tmp_path) -> None:
    import torch
    from PySide6.QtCore import QCoreApplication, QEvent

    from app.main_window import MainWindow
    from app.models import default_source, load_model
    from app.settings import LabSettings, ini_settings
    from app.state import AppState
    from core.sampling import DEFAULT_MODELS

    if 2 not in DEFAULT_MODELS or not DEFAULT_MODELS[2].exists():
        pytest.skip("no default model for two persons")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    sampler = load_model(default_source(2))
    windows = []

    def open_window() -> MainWindow:
        state = AppState()
        state.set_model(sampler, default_source(2))
        window = MainWindow(
            state,
            settings=LabSettings(ini_settings(tmp_path / "lab.ini")),
            report_error=lambda title, text: pytest.fail(f"{title}: {text}"),
            threaded=False,
            manual_clock=True,
        )
        window.resize(900, 640)
        window.show()
        qtbot.waitExposed(window)
        windows.append(window)
        return window

    try:
        window = open_window()
        scene = window.viewport.scene
        assert not window.trails_action.isChecked() and not window.ghost_action.isChecked()
        assert scene.persons[0].trail_actor is None  # nothing built while off
        window.trails_action.trigger()
        window.ghost_action.trigger()
        assert scene.trails and scene.ghost
        assert all(p.trail_actor.GetVisibility() for p in scene.persons)
        window.state.set_frame(10)
        np.testing.assert_allclose(
            scene.persons[1].trail.points, scene.motion.joints[1, :11, 0], atol=1e-6
        )
        compare = window.show_compare()
        for side in compare.view.scene.scenes:
            assert side.trails and side.ghost
        window.trails_action.trigger()  # off again, in both tabs
        assert not scene.trails
        assert not any(s.trails for s in compare.view.scene.scenes)
        assert not scene.persons[0].trail_actor.GetVisibility()
        window.close()

        again = open_window()  # remembered: ghost on, trails off
        assert again.ghost_action.isChecked() and not again.trails_action.isChecked()
        assert again.viewport.scene.ghost and not again.viewport.scene.trails
    finally:
        for w in windows:
            w.close()
            w.deleteLater()
        QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
        torch.set_num_threads(threads)
