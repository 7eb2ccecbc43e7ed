"""Shared test set-up: a headless-safe Qt platform, hand-made motions, and checks that no
app widget and no VTK object (plotter, render window, renderer, actor) outlives a ``gui``
test."""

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

# Under pytest-xdist (`make test` runs one worker per core) each worker is one core's
# worth: more intra-op threads would only make the workers fight over the cores.
if os.environ.get("PYTEST_XDIST_WORKER"):
    torch.set_num_threads(1)

from motions import walking_motion  # noqa: E402  (tests/ is on sys.path)

from core.motion import Motion  # noqa: E402

_CALL_REPORT = pytest.StashKey[pytest.TestReport]()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """Keep the outcome of the test body: the leak check stays quiet after a failure."""
    report = yield
    if report.when == "call":
        item.stash[_CALL_REPORT] = report
    return report


@pytest.fixture(autouse=True)
def no_vtk_object_outlives_its_test(request):
    """In ``gui`` tests: record every plotter (with its render window, interactor and
    renderers) and actor made during the test, and fail its teardown naming those still
    alive once the test's fixtures are torn down, Qt's pending deletions are done and the
    garbage is collected. Yields the `vtk_leaks.VtkTracker` (None outside ``gui`` tests)."""
    if request.node.get_closest_marker("gui") is None:
        yield None
        return
    from vtk_leaks import VtkTracker

    tracker = VtkTracker()
    with pytest.MonkeyPatch.context() as patches:
        tracker.install(patches)
        yield tracker
        report = request.node.stash.get(_CALL_REPORT, None)
        if report is None or report.failed:
            return  # the failure is the news; its traceback still holds the test's objects
        # The fixtures set up after this one are torn down by now, but pytest keeps their
        # values (a window, a plotter) in ``funcargs`` until the whole teardown is over.
        request.node.funcargs.clear()
        leaked = tracker.leaks()
        tracker.close_leaked()
    assert not leaked, f"{len(leaked)} VTK object(s) outlived the test:\n" + "\n".join(leaked)


@pytest.fixture(autouse=True)
def no_lab_widget_outlives_its_test(request):
    """In ``gui`` tests: no top-level widget of the app (a window, a panel) is left once the
    test's fixtures are torn down and Qt's pending deletions are done."""
    if request.node.get_closest_marker("gui") is None:
        yield
        return
    request.getfixturevalue("qapp")
    yield
    from PySide6.QtCore import QCoreApplication, QEvent
    from PySide6.QtWidgets import QApplication

    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    left = [type(w).__name__ for w in QApplication.topLevelWidgets()
            if type(w).__module__.startswith("app.")]  # fmt: skip
    assert not left, f"{len(left)} app widget(s) outlived the test: {', '.join(left)}"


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
