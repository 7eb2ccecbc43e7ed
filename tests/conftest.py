"""Shared test set-up: a headless-safe Qt platform and hand-made motions."""

from __future__ import annotations

import os
import sys

import pytest
import torch

# Without a display (no `xvfb-run`, no desktop session) Qt would abort on the xcb plugin:
# fall back to Qt's offscreen platform. A DISPLAY set by xvfb-run or a desktop wins, and
# so does an explicit QT_QPA_PLATFORM.
if (
    sys.platform.startswith("linux")
    and not os.environ.get("DISPLAY")
    and not os.environ.get("WAYLAND_DISPLAY")
):
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("QT_API", "pyside6")  # pyvistaqt goes through qtpy

from motions import walking_motion  # noqa: E402  (tests/ is on sys.path)

from core.motion import Motion  # noqa: E402


@pytest.fixture
def walking() -> Motion:
    """Two NTU-25 persons walking for 30 frames at 30 fps."""
    return walking_motion(persons=2, frames=30)


@pytest.fixture(scope="module")
def one_torch_thread():
    """Small model work: extra intra-op threads only fight over the shared test machine.

    Opt in per module with ``pytest.mark.usefixtures("one_torch_thread")``.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def plotter():
    """An off-screen 320×240 pyvista plotter, closed after the test."""
    import pyvista as pv

    p = pv.Plotter(off_screen=True, window_size=(320, 240))
    yield p
    p.close()
