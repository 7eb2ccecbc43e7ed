"""The main window plays, pauses and scrubs a fixed motion; closing it frees the viewport."""

from __future__ import annotations

import numpy as np
import pytest
from motions import walking_motion
from PySide6.QtCore import Qt
from PySide6.QtGui import QGuiApplication, QImage

from app.main_window import MainWindow, run_app

pytestmark = pytest.mark.gui


def _has_gl_display() -> bool:
    """Qt's offscreen platform cannot host the QOpenGLWidget viewport (it stays blank)."""
    return QGuiApplication.platformName() not in ("offscreen", "minimal")


def _open(qtbot, motion) -> MainWindow:
    w = MainWindow()  # no model: the window plays the fixed clip
    w.show_motion(motion)
    w.resize(480, 360)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    return w


@pytest.fixture
def window(qtbot, walking):
    w = _open(qtbot, walking)
    w.state.set_playing(True)
    yield w
    w.close()


def test_timer_advances_pause_stops_slider_scrubs(qtbot, window, walking) -> None:
    state, bar = window.state, window.playback_bar
    assert state.playing and window.clock.running
    qtbot.waitUntil(lambda: state.frame >= 3, timeout=5000)

    qtbot.mouseClick(bar.play_button, Qt.MouseButton.LeftButton)
    assert not state.playing and not window.clock.running
    assert bar.play_button.text() == "Play"
    paused_at = state.frame
    qtbot.wait(300)
    assert state.frame == paused_at

    bar.slider.setValue(7)
    scene = window.viewport.scene
    assert scene.frame == 7
    for p, person in enumerate(scene.persons):
        np.testing.assert_array_equal(person.joints.points, walking.joints[p, 7])
    assert bar.frame_label.text().strip() == f"8/{walking.num_frames}"

    state.set_playing(True)
    qtbot.waitUntil(lambda: state.frame != 7, timeout=5000)


def test_playback_loops_to_the_first_frame(qtbot, window, walking) -> None:
    window.clock.manual = True
    window.state.set_playing(False)
    window.playback_bar.slider.setValue(walking.num_frames - 1)
    window.state.set_playing(True)
    window.clock.advance(1000 / walking.fps)
    assert window.state.frame == 0


def test_close_frees_the_viewport(qtbot, walking) -> None:
    w = _open(qtbot, walking)
    w.state.set_playing(True)
    w.close()
    assert not w.clock.running and not w.generator.busy
    # pyvista's plotter is closed and the VTK render window released with its GL context.
    plotter = w.viewport.plotter
    assert plotter._closed
    assert plotter._RenderWindow is None
    assert w.viewport.scene.plotter is plotter


def test_run_app_saves_a_screenshot_and_quits(qtbot, tmp_path) -> None:
    shot = tmp_path / "shots" / "window.png"
    code = run_app([], lambda: walking_motion(persons=3, frames=20), screenshot=str(shot))
    assert code == 0
    image = QImage(str(shot))
    assert image.width() > 200 and image.height() > 200
    if _has_gl_display():
        # The viewport drew the figures: some saturated (person-coloured) pixels exist.
        image = image.convertToFormat(QImage.Format.Format_RGB888)
        rgb = (
            np.frombuffer(image.constBits(), np.uint8)
            .reshape(image.height(), image.bytesPerLine())[:, : 3 * image.width()]
            .reshape(image.height(), image.width(), 3)
        )
        saturation = rgb.max(-1).astype(int) - rgb.min(-1)
        assert (saturation > 40).mean() > 0.002


def test_show_motion_replaces_the_clip(qtbot, window) -> None:
    window.state.set_playing(False)
    window.state.set_frame(20)
    solo = walking_motion(persons=1, frames=12, fps=15.0)
    fast = window.clock.interval_ms
    window.show_motion(solo)
    assert window.viewport.scene.motion is solo
    # bones, joints, grid, caption
    assert len(window.viewport.plotter.renderer.actors) == 2 * 1 + 2
    assert window.playback_bar.slider.maximum() == 11 and window.state.frame == 11
    assert window.state.fps == 15.0 and window.clock.interval_ms > fast  # slower clip
