"""The VTK leak check of ``gui`` tests (`vtk_leaks.VtkTracker`) can fail: it names a plotter
kept alive, its render window, renderer and actors, and an actor only C++ still holds."""

from __future__ import annotations

import pytest
import pyvista as pv
from vtkmodules.vtkCommonCore import vtkCollection

from viewers.skeleton_scene import SkeletonScene

pytestmark = pytest.mark.gui


def test_a_plotter_kept_alive_is_named(no_vtk_object_outlives_its_test, walking) -> None:
    tracker = no_vtk_object_outlives_its_test
    assert tracker is not None and tracker.leaks() == []  # nothing made yet
    kept = [pv.Plotter(off_screen=True, window_size=(64, 48))]
    scene = SkeletonScene(kept[0], walking)
    # The plotter, its render window, interactor and renderer; bones and joints each, grid,
    # text and the legend of persons.
    assert tracker.watched == 4 + 2 * walking.num_persons + 3
    del scene
    kept[0].close()  # closed but still referenced: the Plotter object itself leaks

    leaked = tracker.leaks()  # its render window and actors went with close(), not the rest
    assert len(leaked) == 2, leaked
    assert leaked[0].startswith("Plotter #1 (made at tests/test_vtk_leaks.py:")
    assert leaked[0].endswith("Python referrers: list")
    assert leaked[1].startswith("renderer 0 of Plotter #1")

    kept.append(pv.Plotter(off_screen=True, window_size=(64, 48)))  # not closed
    scene = SkeletonScene(kept[1], walking)
    leaked = tracker.leaks()
    assert any(name.startswith("render window of Plotter #2") for name in leaked)
    assert any(name.startswith("renderer 0 of Plotter #2") for name in leaked)
    assert any(name.startswith("interactor of Plotter #2") for name in leaked)
    actors = [n for n in leaked if n.startswith(("Actor of Plotter #2", "Text of Plotter #2"))]
    assert len(actors) == 2 * walking.num_persons + 2
    assert all("added at viewers/skeleton_scene.py:" in name for name in actors)

    # An actor that only a C++ container holds (its Python wrapper is gone) is found, too.
    holder = vtkCollection()
    holder.AddItem(scene.persons[0].bones_actor)
    kept[1].close()
    del scene
    kept.clear()
    leaked = tracker.leaks()
    assert len(leaked) == 1 and leaked[0].startswith("Actor of Plotter #2"), leaked
    assert "1 other VTK reference(s), Python referrers: none" in leaked[0]

    holder.RemoveAllItems()
    assert tracker.leaks() == []  # all released: this test's own teardown check passes
