"""`SkeletonScene` rendered off-screen: actors are built once, frames only move points."""

from __future__ import annotations

import numpy as np
import pytest

from viewers.skeleton_scene import CAMERA_PRESETS, PERSON_COLOURS, SkeletonScene, side_colours

pytestmark = pytest.mark.gui


def test_actors_are_built_once_and_points_follow_the_frame(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    actors = dict(plotter.renderer.actors)
    # Per person a bones and a joints actor, plus the ground grid and the caption.
    assert len(actors) == 2 * walking.num_persons + 2 + 1  # and the legend of persons
    for i in (5, 17, 0, walking.num_frames - 1):
        scene.set_frame(i)
        assert plotter.renderer.actors == actors
        for p, person in enumerate(scene.persons):
            np.testing.assert_array_equal(person.bones.points, walking.joints[p, i])
            np.testing.assert_array_equal(person.joints.points, walking.joints[p, i])
        assert f"frame {i + 1}/{walking.num_frames}" in scene.caption.input


def test_screenshot_changes_between_frames(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    scene.set_frame(0)
    first = plotter.screenshot(return_img=True)
    scene.set_frame(15)
    later = plotter.screenshot(return_img=True)
    assert first.shape == later.shape == (240, 320, 3)
    changed = np.any(first != later, axis=-1).mean()
    assert changed > 0.002, f"only {changed:.2%} of the pixels changed"


def test_every_camera_preset_keeps_the_group_in_view(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    for preset in CAMERA_PRESETS:
        scene.set_camera(preset)
        scene.set_frame(3)
        img = plotter.screenshot(return_img=True).astype(int)
        coloured = (img.max(-1) - img.min(-1)) > 40  # saturated: a person, not grid or text
        assert coloured.mean() > 0.002, preset
    with pytest.raises(ValueError, match="presets are"):
        scene.set_camera("behind")


def test_frame_out_of_range_is_refused(plotter, walking) -> None:
    scene = SkeletonScene(plotter, walking)
    with pytest.raises(IndexError, match="out of range"):
        scene.set_frame(walking.num_frames)


def test_sides_are_shaded_apart_for_five_persons() -> None:
    shades = [side_colours(c) for c in PERSON_COLOURS[:5]]
    for centre, left, right in shades:
        assert left.astype(int).sum() > centre.astype(int).sum() > right.astype(int).sum()
    centres = {tuple(c) for c, _, _ in shades}
    assert len(centres) == 5
