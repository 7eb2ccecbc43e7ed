"""Shared test set-up: a headless-safe Qt platform and hand-made motions."""

from __future__ import annotations

import os
import sys

import pytest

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
