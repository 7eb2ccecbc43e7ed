"""`SkeletonScene.set_motion`: a clip of the same layout reuses the actors (live resampling)."""

from __future__ import annotations

import numpy as np
import pytest
from motions import walking_motion

from viewers.skeleton_scene import PERSON_COLOURS, SkeletonScene, side_colours

pytestmark = pytest.mark.gui


def test_same_layout_updates_meshes_in_place(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    scene.set_frame(12)
    actors = dict(plotter.renderer.actors)
    meshes = [(p.bones, p.joints) for p in scene.persons]
    other = walking_motion(persons=2, frames=20)
    other.joints[..., 0] += 0.7
    assert scene.set_motion(other) is True
    assert plotter.renderer.actors == actors
    assert [(p.bones, p.joints) for p in scene.persons] == meshes
    assert scene.frame == 12 and scene.num_frames == 20
    for p, person in enumerate(scene.persons):
        np.testing.assert_array_equal(person.joints.points, other.joints[p, 12])
    scene.set_motion(walking_motion(persons=2, frames=5))  # the frame is clamped
    assert scene.frame == 4 and "frame 5/5" in scene.caption.input


def test_other_person_count_replaces_the_person_actors(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    assert scene.set_motion(walking_motion(persons=5, frames=10), frame=0) is False
    assert len(plotter.renderer.actors) == 2 * 5 + 3  # bones + joints each, grid, caption, legend
    assert len(scene.persons) == 5
    scene.set_motion(walking_motion(persons=1, frames=10))
    assert len(plotter.renderer.actors) == 2 * 1 + 2


def test_person_colours_repeat_with_the_given_period(plotter) -> None:
    grid = walking_motion(persons=4, frames=6)
    scene = SkeletonScene(plotter, grid, person_colours=PERSON_COLOURS[:2])
    centre = [tuple(side_colours(PERSON_COLOURS[p % 2])[0]) for p in range(4)]
    spine = 0  # a centre joint
    assert [tuple(p.joints.point_data["rgb"][spine]) for p in scene.persons] == centre
    scene.set_motion(grid, person_colours=PERSON_COLOURS[:4])  # recoloured in place
    centre = [tuple(side_colours(PERSON_COLOURS[p])[0]) for p in range(4)]
    assert [tuple(p.joints.point_data["rgb"][spine]) for p in scene.persons] == centre
