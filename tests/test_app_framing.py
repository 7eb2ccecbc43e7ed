"""In the window: the camera refits new clips (handshake → follow), Fit view (F) and
re-choosing a preset bring the view back, grids render once per change in rows and columns
with seed labels, the status bar shows sampling and drawing times, the legend names the
persons, and the render quality follows the OpenGL renderer."""

from __future__ import annotations

import re

import numpy as np
import pytest
from PySide6.QtCore import QCoreApplication, QEvent, Qt
from PySide6.QtWidgets import QApplication

from app.main_window import MainWindow
from app.models import default_source, load_model
from app.settings import LabSettings
from app.state import AppState
from viewers.framing import projected_display_points
from viewers.render_quality import default_antialias, is_software_renderer

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]


@pytest.fixture(scope="module")
def sampler2():
    return load_model(default_source(2))


@pytest.fixture
def window(qtbot, sampler2):
    state = AppState()
    state.set_model(sampler2, default_source(2))
    state.set_action("handshake")
    state.set_frames(20)  # few frames: quick to sample, still a whole clip to fit
    window = MainWindow(
        state,
        settings=LabSettings(),
        report_error=lambda title, text: pytest.fail(f"{title}: {text}"),
        threaded=False,
        manual_clock=True,
    )
    window.resize(560, 420)
    window.show()
    qtbot.waitExposed(window)
    yield window
    window.close()
    window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)


def joints_in_view(window: MainWindow) -> bool:
    """Every joint of every frame of the clip projects inside the viewport, stepping the
    frames (the follow camera tracks the group)."""
    scene = window.viewport.scene
    renderer = scene._renderer
    width, height = renderer.GetSize()
    for frame in range(scene.num_frames):
        scene.set_frame(frame, render=False)
        xy = projected_display_points(renderer, scene.motion.joints[:, frame])
        if xy.min() < 0 or (xy[:, 0] > width).any() or (xy[:, 1] > height).any():
            return False
    return True


def choose(window: MainWindow, action: str) -> None:
    panel = window.generation_panel
    row = next(i for i in range(panel.action_list.count())
               if panel.action_list.item(i).text() == action)  # fmt: skip
    panel.action_list.setCurrentRow(row)
    window.generator.flush()


def test_handshake_then_follow_refits_the_camera(window) -> None:
    assert window.viewport.camera_preset == "front" and joints_in_view(window)
    before = window.viewport.plotter.camera.position
    choose(window, "follow")
    assert window.state.action == "follow" and window.viewport.rebuilt == 1  # actors reused
    assert window.viewport.plotter.camera.position != before
    assert joints_in_view(window)
    assert not window.viewport.camera_moved


def test_a_moved_camera_is_kept_until_fit_view(window, qtbot) -> None:
    camera = window.viewport.plotter.camera
    camera.Azimuth(50)
    camera.Zoom(3.0)  # the user orbits and zooms in: joints leave the view
    assert window.viewport.camera_moved and not joints_in_view(window)
    moved = camera.position
    choose(window, "push")  # a new clip does not take the camera back
    assert camera.position == moved
    window.activateWindow()
    window.viewport.setFocus()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is window, timeout=3000)
    qtbot.keyClick(window.viewport, Qt.Key.Key_F)  # View → Fit view
    assert not window.viewport.camera_moved and joints_in_view(window)


def test_choosing_the_current_preset_again_reapplies_it(window) -> None:
    bar = window.playback_bar
    bar.camera_box.setCurrentText("side")
    fitted = window.viewport.plotter.camera.position
    window.viewport.plotter.camera.Elevation(40)
    assert window.viewport.camera_moved
    QCoreApplication.processEvents()  # the user's next click comes after the event loop ran
    bar.camera_box.activated.emit(bar.camera_box.currentIndex())  # the user picks "side" again
    assert window.viewport.camera_preset == "side" and not window.viewport.camera_moved
    np.testing.assert_allclose(window.viewport.plotter.camera.position, fitted, atol=1e-9)
    bar.fit_button.click()
    assert joints_in_view(window)


def test_a_grid_renders_once_in_rows_and_columns_with_seed_labels(window) -> None:
    renders = []
    window.viewport.plotter.render_window.AddObserver("StartEvent", lambda *_: renders.append(1))
    window.generation_panel.grid_spin.setValue(8)
    window.generator.flush()
    assert len(renders) == 1  # 32 new actors, one render
    motion = window.viewport.scene.motion
    assert (motion.metadata["rows"], motion.metadata["columns"]) == (2, 4)
    assert len(np.unique(motion.joints[:, 0, 0, 2].round(1))) > 1  # rows stand apart in depth
    assert window.viewport.scene.cell_labels == tuple(f"seed {s}" for s in range(8))
    assert window.viewport.scene.labels_actor is not None
    assert joints_in_view(window)
    assert re.fullmatch(r"sampled in \d+ ms, drawn in \d+ ms", window.timing_label.text())
    renders.clear()
    window.generation_panel.grid_spin.setValue(1)
    window.generator.flush()
    assert len(renders) == 1 and window.viewport.scene.labels_actor is None


def test_the_legend_names_each_person_and_role(window) -> None:
    scene = window.viewport.scene
    assert [text for text, _ in scene.legend_entries] == ["person 1 · actor", "person 2 · partner"]
    assert scene.legend_actor is not None and scene.legend_actor.GetNumberOfEntries() == 2
    window.generation_panel.grid_spin.setValue(3)
    window.generator.flush()  # a grid: one entry per role, coloured as in every cell
    assert len(window.viewport.scene.legend_entries) == 2


def test_the_frame_counter_shows_the_frame_drawn(window) -> None:
    window.state.set_playing(True)
    window.clock.advance(170)  # 30 fps × 1×: 5.1 frames of wall time; frames are skipped
    scene = window.viewport.scene
    assert scene.frame == window.state.frame == 5
    assert window.playback_bar.frame_label.text().strip() == f"{scene.frame + 1}/20"
    assert f"frame {scene.frame + 1}/20" in scene.caption.input


def test_render_quality_defaults_off_on_software_opengl(window) -> None:
    assert is_software_renderer("llvmpipe (LLVM 15.0.6, 256 bits)")
    assert is_software_renderer("softpipe") and is_software_renderer("Mesa X11")
    assert not is_software_renderer("Mesa Intel(R) UHD Graphics 620 (KBL GT2)")
    assert default_antialias("NVIDIA GeForce RTX 3060/PCIe/SSE2")
    viewport = window.viewport
    if viewport.gl_renderer:  # a GL context exists (xvfb-run or a desktop)
        assert viewport.antialias == default_antialias(viewport.gl_renderer)
        assert window.antialias_action.isChecked() == viewport.antialias
    window.antialias_action.setChecked(not viewport.antialias)
    assert window.antialias_action.isChecked() == viewport.antialias
