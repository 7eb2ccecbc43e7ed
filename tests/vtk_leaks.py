"""Which VTK objects outlive a test: plotters, their render windows, renderers and actors.

`VtkTracker.install` wraps the constructors of ``pyvista.Plotter`` and
``pyvistaqt.QtInteractor`` and ``pyvista.Renderer.add_actor``: every plotter made while it
is installed is recorded with its render window, interactor and renderers, and so is every
actor added to a renderer. VTK objects are watched through ``vtkWeakReference``, a C++ weak
pointer: it still sees an object that a C++ container holds after its Python wrapper went
away (a Python ``weakref`` would not, and a ``DeleteEvent`` observer is dropped by
pyvista's own ``RemoveAllObservers``). The plotters, which are Python objects, are watched
through ``weakref``. `VtkTracker.leaks` names what is still alive.
"""

from __future__ import annotations

import functools
import gc
import os
import sys
import weakref
from collections.abc import Callable
from contextlib import suppress

import pytest
import pyvista as pv
from pyvistaqt import QtInteractor
from vtkmodules.vtkCommonCore import vtkObject, vtkWeakReference

_PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
_VENV = os.path.join(_PROJECT, ".venv") + os.sep
_THIS = os.path.abspath(__file__)


def _made_at() -> str:
    """``path:line`` of the innermost project frame (app/, viewers/, tests/) that called in."""
    frame = sys._getframe(1)
    while frame is not None:
        path = frame.f_code.co_filename
        if path.startswith(_PROJECT) and not path.startswith(_VENV) and path != _THIS:
            return f"{path[len(_PROJECT) :]}:{frame.f_lineno}"
        frame = frame.f_back
    return "?"


class VtkTracker:
    """Records the VTK objects made while installed; `leaks` names the ones still alive."""

    def __init__(self) -> None:
        self._watched: list[tuple[str, Callable[[], object | None]]] = []
        self._plotters: list[weakref.ref] = []
        self._owners: dict[str, str] = {}  # renderer address -> name of its plotter

    def install(self, monkeypatch: pytest.MonkeyPatch) -> None:
        """Wrap the plotter constructors and ``Renderer.add_actor`` (undone by ``monkeypatch``)."""
        for cls in (pv.Plotter, QtInteractor):
            monkeypatch.setattr(cls, "__init__", self._recording_init(cls.__init__))
        add_actor = pv.Renderer.add_actor

        @functools.wraps(add_actor)
        def recording_add_actor(renderer, actor, *args, **kwargs):
            result = add_actor(renderer, actor, *args, **kwargs)
            added = result[0] if isinstance(result, tuple) else actor
            if isinstance(added, vtkObject):
                owner = self._owners.get(renderer.__this__, "an unrecorded plotter")
                self.watch(added, f"{type(added).__name__} of {owner}, added at {_made_at()}")
            return result

        monkeypatch.setattr(pv.Renderer, "add_actor", recording_add_actor)

    def _recording_init(self, init):
        @functools.wraps(init)
        def recording_init(plotter, *args, **kwargs):
            init(plotter, *args, **kwargs)
            self.watch_plotter(plotter)

        return recording_init

    def watch(self, obj: object, name: str) -> None:
        """Watch one object: a VTK object through a C++ weak pointer, others by weakref."""
        if isinstance(obj, vtkObject):
            ref = vtkWeakReference()
            ref.Set(obj)
            self._watched.append((name, ref.Get))
        else:
            self._watched.append((name, weakref.ref(obj)))

    def watch_plotter(self, plotter: pv.BasePlotter) -> None:
        """Watch a plotter, its render window and interactor, and its renderers."""
        name = f"{type(plotter).__name__} #{len(self._plotters) + 1} (made at {_made_at()})"
        self._plotters.append(weakref.ref(plotter))
        self.watch(plotter, name)
        window = plotter.render_window
        if window is not None:
            self.watch(window, f"render window of {name}")
            if window.GetInteractor() is not None:
                self.watch(window.GetInteractor(), f"interactor of {name}")
        for k, renderer in enumerate(plotter.renderers):
            self.watch(renderer, f"renderer {k} of {name}")
            self._owners[renderer.__this__] = name

    @property
    def watched(self) -> int:
        return len(self._watched)

    def alive(self) -> list[str]:
        """What is still alive, each named with who holds it (as far as is known)."""
        found = []
        for name, get in self._watched:
            obj = get()
            if obj is not None:
                found.append(f"{name}: {_holders(obj)}")
            del obj
        return found

    def leaks(self) -> list[str]:
        """Run Qt's pending deletions and the garbage collector, then return `alive`."""
        from PySide6.QtCore import QCoreApplication, QEvent

        if QCoreApplication.instance() is not None:
            QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
        gc.collect()
        return self.alive()

    def close_leaked(self) -> None:
        """Close the plotters still alive, so that a leak does not disturb later tests."""
        for ref in self._plotters:
            plotter = ref()
            if plotter is not None and not getattr(plotter, "_closed", True):
                with suppress(Exception):
                    plotter.close()


def _holders(obj: object) -> str:
    """Who keeps ``obj``: the types of its Python referrers, or VTK's reference count."""
    referrers = [r for r in gc.get_referrers(obj) if not isinstance(r, type(sys._getframe()))]
    kinds = sorted({type(r).__name__ for r in referrers})
    python = f"Python referrers: {', '.join(kinds) or 'none'}"
    if isinstance(obj, vtkObject):
        # One of VTK's references is the Python wrapper's (the one Get() returned).
        return f"{obj.GetReferenceCount() - 1} other VTK reference(s), {python}"
    return python
