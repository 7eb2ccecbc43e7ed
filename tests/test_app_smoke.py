"""The main window plays, pauses and scrubs a motion; closing it frees the viewport."""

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


@pytest.fixture
def window(qtbot, walking):
    w = MainWindow(lambda: walking)
    w.resize(480, 360)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.close()


def test_timer_advances_pause_stops_slider_scrubs(qtbot, window, walking) -> None:
    assert window.playing
    assert window.timer.interval() == round(1000 / walking.fps)
    qtbot.waitUntil(lambda: window.frame >= 3, timeout=5000)

    qtbot.mouseClick(window.play_button, Qt.MouseButton.LeftButton)
    assert not window.playing
    assert window.play_button.text() == "Play"
    paused_at = window.frame
    qtbot.wait(300)
    assert window.frame == paused_at

    window.slider.setValue(7)
    assert window.scene.frame == 7
    for p, person in enumerate(window.scene.persons):
        np.testing.assert_array_equal(person.joints.points, walking.joints[p, 7])
    assert window.frame_label.text().strip() == f"8/{walking.num_frames}"

    window.set_playing(True)
    qtbot.waitUntil(lambda: window.frame != 7, timeout=5000)


def test_playback_loops_to_the_first_frame(qtbot, window, walking) -> None:
    window.set_playing(False)
    window.slider.setValue(walking.num_frames - 1)
    window._advance()
    assert window.frame == 0


def test_close_frees_the_viewport(qtbot, walking) -> None:
    w = MainWindow(lambda: walking)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    w.close()
    assert not w.timer.isActive()
    # pyvista's plotter is closed and the VTK render window released with its GL context.
    assert w.viewport._closed
    assert w.viewport._RenderWindow is None
    assert w.scene.plotter is w.viewport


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


def test_set_motion_replaces_the_clip(qtbot, window) -> None:
    solo = walking_motion(persons=1, frames=12, fps=15.0)
    window.set_motion(solo)
    assert window.scene.motion is solo
    assert len(window.viewport.renderer.actors) == 2 * 1 + 2  # bones, joints, grid, caption
    assert window.slider.maximum() == 11 and window.frame == 0
    assert window.timer.interval() == round(1000 / 15.0)
