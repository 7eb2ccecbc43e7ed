"""Framing: from the rendered camera, every joint of every frame projects inside the view,
for each preset and 1–5 persons, in a scene, side by side, in video frames and montages."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from vtkmodules.vtkRenderingCore import vtkCoordinate

from core.data.synthetic import synthetic_clip
from core.motion import Motion
from viewers.framing import camera_fit, projected_display_points
from viewers.side_by_side import SideBySideScene
from viewers.skeleton_scene import CAMERA_PRESETS, SkeletonScene
from viewers.video import OffscreenFrames, VideoSettings

pytestmark = pytest.mark.gui

SIZE = (160, 120)
CLIPS = {1: "walk", 2: "follow", 3: "gather", 4: "brawl", 5: "gather"}  # 4: synthetic only


@pytest.fixture(scope="module")
def clips() -> dict[int, Motion]:
    """A synthetic clip per person count, every 4th frame (the framing sees all of them)."""
    out = {}
    for persons, action in CLIPS.items():
        m = synthetic_clip(action, persons, 0)
        out[persons] = Motion(m.joints[:, ::4], m.skeleton, m.fps, m.action)
    return out


def display_points(renderer, points: np.ndarray) -> np.ndarray:
    """World → display pixels through VTK's own transform (`vtkCoordinate`)."""
    coordinate = vtkCoordinate()
    coordinate.SetCoordinateSystemToWorld()
    out = []
    for p in np.asarray(points, dtype=np.float64).reshape(-1, 3):
        coordinate.SetValue(*p)
        out.append(coordinate.GetComputedDoubleDisplayValue(renderer))
    return np.array(out)


def assert_in_view(renderer, points: np.ndarray) -> None:
    x0, y0 = renderer.GetOrigin()
    width, height = renderer.GetSize()
    # The camera's composite projection; `test_fit_is_exact_for_the_projection_it_assumes`
    # checks it against VTK's own world → display transform.
    xy = projected_display_points(renderer, points)
    assert (xy[:, 0] >= x0).all() and (xy[:, 0] <= x0 + width).all(), xy[:, 0].min()
    assert (xy[:, 1] >= y0).all() and (xy[:, 1] <= y0 + height).all(), xy[:, 1].min()


def assert_every_frame_in_view(plotter, scene: SkeletonScene) -> None:
    """Step through the clip (the follow camera moves) and project each frame's joints."""
    for frame in range(scene.num_frames):
        scene.set_frame(frame, render=False)
        assert_in_view(scene._renderer, scene.motion.joints[:, frame])


@pytest.mark.parametrize("persons", sorted(CLIPS))
def test_every_joint_of_every_frame_is_in_view(plotter_small, clips, persons) -> None:
    motion = clips[persons]
    scene = SkeletonScene(plotter_small, motion)
    for preset in CAMERA_PRESETS:
        scene.set_camera(preset, render=False)
        plotter_small.screenshot(return_img=True)  # the camera as rendered
        assert_every_frame_in_view(plotter_small, scene)


def test_a_new_clip_is_refitted_unless_the_user_moved_the_camera(plotter_small, clips) -> None:
    scene = SkeletonScene(plotter_small, clips[2], camera="front")
    far = Motion(clips[2].joints + np.array([6.0, 0.0, 0.0], np.float32), clips[2].skeleton)
    scene.set_motion(far, render=False)  # same layout, moved away: refitted all the same
    assert_every_frame_in_view(plotter_small, scene)
    plotter_small.camera.Azimuth(35)  # the user orbits
    assert scene.camera_moved
    before = plotter_small.camera.position
    scene.set_motion(clips[2], render=False)
    assert plotter_small.camera.position == before  # the user's view is kept
    scene.fit(render=False)
    assert not scene.camera_moved
    assert_every_frame_in_view(plotter_small, scene)


def test_fit_is_exact_for_the_projection_it_assumes(clips) -> None:
    """The fitted distance is the smallest that keeps every point inside the margin."""
    joints = clips[3].joints
    plotter = pv.Plotter(off_screen=True, window_size=SIZE)
    try:
        fit = camera_fit(joints, "side", aspect=SIZE[0] / SIZE[1], margin=0.0)
        camera = plotter.renderer.camera
        camera.focal_point, camera.position, camera.up = fit.focal, fit.position, fit.up
        xy = projected_display_points(plotter.renderer, joints.reshape(-1, 3))
        np.testing.assert_allclose(xy, display_points(plotter.renderer, joints), atol=1e-6)
        slack = np.r_[xy.min(0), np.subtract(SIZE, xy.max(0))]
        assert slack.min() == pytest.approx(0.0, abs=0.5)  # one side touches the edge
    finally:
        plotter.close()


def test_linked_side_by_side_views_fit_both_clips(clips) -> None:
    plotter = pv.Plotter(off_screen=True, window_size=(2 * SIZE[0], SIZE[1]), shape=(1, 2))
    try:
        wide = Motion(clips[2].joints * np.array([3.0, 1.0, 1.0], np.float32), clips[2].skeleton)
        scene = SideBySideScene(plotter, [clips[2], wide])
        for preset in CAMERA_PRESETS:
            scene.set_camera(preset, render=False)
            for frame in range(scene.num_frames):
                scene.set_frame(frame, render=False)
                for k, sub in enumerate(scene.scenes):
                    assert_in_view(sub._renderer, sub.motion.joints[:, scene.clip_frame(k)])
    finally:
        plotter.close()


def test_video_frames_are_framed_and_scaled_with_the_size(clips) -> None:
    settings = VideoSettings(width=192, height=108, camera="front", antialias=False)
    with OffscreenFrames(clips[5], settings) as frames:
        scene = frames.scene.scenes[0]
        assert frames.frame(0).shape == (108, 192, 3)
        assert_every_frame_in_view(frames.plotter, scene)
        small_width = scene.persons[0].bones_actor.prop.line_width
    big = VideoSettings(width=1920, height=1080, camera="front", antialias=False)
    assert big.scale == pytest.approx(2.25)
    plotter = pv.Plotter(off_screen=True, window_size=SIZE)
    try:
        scene = SkeletonScene(plotter, clips[5], scale=big.scale)
        assert scene.persons[0].bones_actor.prop.line_width == pytest.approx(
            big.scale * small_width / settings.scale
        )
        assert scene.caption.GetTextProperty().GetFontSize() > 2 * 12
    finally:
        plotter.close()


@pytest.fixture
def plotter_small():
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    yield p
    p.close()
