"""The legend of persons (scene, video, montage) and the montage's "generated | real" header."""

from __future__ import annotations

import numpy as np
import pytest
from motions import walking_motion

from core.motion import Motion
from viewers.legend import legend_entries, person_roles
from viewers.montage import HEADER_HEIGHT, LABEL_WIDTH, montage
from viewers.skeleton_scene import PERSON_COLOURS, SkeletonScene
from viewers.video import OffscreenFrames, VideoSettings

pytestmark = pytest.mark.gui


def test_entries_name_persons_and_the_roles_the_data_set_gives() -> None:
    pair = walking_motion(persons=2, frames=4)
    pair.action = "handshake"  # a two-person action of the synthetic data set: actor first
    assert person_roles(pair, 2) == ("actor", "partner")
    assert [t for t, _ in legend_entries(pair, 2, PERSON_COLOURS)] == [
        "person 1 · actor",
        "person 2 · partner",
    ]
    group = walking_motion(persons=5, frames=4)
    group.metadata["roles"] = ["leader", "", "", "", ""]
    entries = legend_entries(group, 5, PERSON_COLOURS)
    assert [t for t, _ in entries] == ["person 1 · leader"] + [f"person {p}" for p in range(2, 6)]
    assert [c for _, c in entries] == list(PERSON_COLOURS[:5])
    assert legend_entries(walking_motion(persons=1, frames=4), 1, PERSON_COLOURS) == []


@pytest.mark.parametrize("persons", [1, 3, 5])
def test_scenes_of_2_to_5_persons_have_a_legend(plotter, persons) -> None:
    scene = SkeletonScene(plotter, walking_motion(persons=persons, frames=4))
    if persons == 1:
        assert scene.legend_actor is None
    else:
        assert scene.legend_actor.GetNumberOfEntries() == persons
        x, y = scene.legend_actor.GetPosition()
        assert x > 0.5 and y > 0.5  # upper right


def test_the_video_legend_and_caption_grow_with_the_picture() -> None:
    motion = walking_motion(persons=3, frames=2)
    sizes = {}
    for height in (240, 480):
        settings = VideoSettings(width=height * 4 // 3, height=height, antialias=False)
        with OffscreenFrames(motion, settings) as frames:
            image = frames.frame(0)
            scene = frames.scene.scenes[0]
            assert scene.legend_actor.GetNumberOfEntries() == 3
            corner = image[: height // 5, -height // 3 :]  # the legend's corner is not blank
            assert (corner < 200).any()
            sizes[height] = scene.caption.GetTextProperty().GetFontSize()
    assert sizes[480] == pytest.approx(2 * sizes[240], abs=2)


def test_montage_header_names_the_columns_and_the_persons() -> None:
    motion = walking_motion(persons=2, frames=4)
    sheet = np.asarray(montage([("a", [motion, motion])], frames=1, tile=60, gap=10))
    header = sheet[:HEADER_HEIGHT]
    assert (header < 128).any()  # the titles are drawn (black)
    left, right = header[:, LABEL_WIDTH : LABEL_WIDTH + 60], header[:, LABEL_WIDTH + 70 :]
    assert (left < 128).any() and (right < 128).any()  # "generated" and "real"
    blue = np.array([0x00, 0x72, 0xB2])
    assert (np.abs(header[:, :LABEL_WIDTH].astype(int) - blue).sum(-1) < 60).any()  # legend
    one = Motion(motion.joints[:1], motion.skeleton)
    assert np.asarray(montage([("a", [one])], frames=1, tile=60)).shape[0] == 60  # no header
