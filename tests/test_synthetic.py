"""The procedural synthetic dataset: API, determinism, physical sanity and action semantics."""

from __future__ import annotations

import numpy as np
import pytest

from core.data.synthetic import (
    FPS,
    GROUP_ACTIONS,
    SINGLE_PERSON_ACTIONS,
    TWO_PERSON_ACTIONS,
    actions_for,
    synthesize,
    synthetic_clips,
)
from core.motion import Motion
from core.skeleton import NTU25

FEET = [NTU25.index(n) for n in ("AnkleLeft", "FootLeft", "AnkleRight", "FootRight")]
WRISTS = [NTU25.index("WristLeft"), NTU25.index("WristRight")]
HANDS_RIGHT = NTU25.index("HandRight")
HEAD = NTU25.index("Head")
ROOT = 0

ALL_CASES = (
    [(a, 1) for a in SINGLE_PERSON_ACTIONS]
    + [(a, 2) for a in TWO_PERSON_ACTIONS]
    + [(a, n) for a in GROUP_ACTIONS for n in (3, 4, 5)]
)


def clip(action: str, persons: int = 1, seed: int = 0, frames: int | None = None) -> Motion:
    return synthesize(action, persons, np.random.default_rng(seed), frames=frames)


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """``(P, T, bones)`` bone lengths."""
    child = [c for c, _ in NTU25.bones]
    parent = [p for _, p in NTU25.bones]
    return np.linalg.norm(joints[:, :, child] - joints[:, :, parent], axis=-1)


def lowest_foot(m: Motion) -> np.ndarray:
    """``(P, T)`` height of the lowest foot joint."""
    return m.joints[:, :, FEET, 1].min(-1)


def heading_deg(m: Motion, person: int = 0) -> np.ndarray:
    """Facing direction per frame, degrees, as ``arctan2(x, z)`` of the forward vector."""
    hips = (
        m.joints[person, :, NTU25.index("HipLeft")] - m.joints[person, :, NTU25.index("HipRight")]
    )
    return np.degrees(np.unwrap(-np.arctan2(hips[:, 2], hips[:, 0])))


# --- API --------------------------------------------------------------------------------


def test_action_lists() -> None:
    assert len(SINGLE_PERSON_ACTIONS) >= 10 and len(TWO_PERSON_ACTIONS) >= 6
    for name in ("walk", "run", "jump", "squat", "wave", "punch", "kick", "bow", "turn"):
        assert name in SINGLE_PERSON_ACTIONS
    assert "sit_down" in SINGLE_PERSON_ACTIONS
    for name in ("handshake", "high_five", "push", "hug", "follow"):
        assert name in TWO_PERSON_ACTIONS
    assert "brawl" in GROUP_ACTIONS
    everything = SINGLE_PERSON_ACTIONS + TWO_PERSON_ACTIONS + GROUP_ACTIONS
    assert len(set(everything)) == len(everything)


def test_actions_for() -> None:
    assert actions_for(1) == SINGLE_PERSON_ACTIONS
    assert actions_for(2) == TWO_PERSON_ACTIONS
    for n in (3, 4, 5):
        assert actions_for(n) == GROUP_ACTIONS
    for bad in (0, 6, -1, 2.0, True, "2"):
        with pytest.raises(ValueError, match="1, 2 or 3-5"):
            actions_for(bad)


@pytest.mark.parametrize(("action", "persons"), ALL_CASES)
def test_clip_layout_and_physics(action: str, persons: int) -> None:
    for seed in range(2):
        m = clip(action, persons, seed)
        assert isinstance(m, Motion)
        assert m.joints.dtype == np.float32
        assert m.joints.shape[0] == persons and m.joints.shape[2:] == (25, 3)
        assert 50 <= m.num_frames <= 120
        assert m.skeleton is NTU25 and m.fps == FPS and m.action == action
        assert isinstance(m.metadata["style"], dict)
        assert np.isfinite(m.joints).all()
        lengths = bone_lengths(m.joints.astype(np.float64))
        assert np.abs(lengths - lengths[:, :1]).max() < 1e-4  # rigid bones
        assert m.joints[..., 1].min() > -0.01  # nothing below the ground
        assert lowest_foot(m).min() > -0.01
        # plausible people: 1.4-1.9 m tall (head joint about 10 cm under the top)
        head = m.joints[:, :, HEAD, 1].max(1)
        assert np.all((head > 1.35) & (head < 2.5))


def test_frames_argument() -> None:
    for action, persons in (("walk", 1), ("hug", 2), ("brawl", 4)):
        for frames in (10, 64, 200):
            assert clip(action, persons, frames=frames).num_frames == frames
    with pytest.raises(ValueError, match="at least"):
        clip("walk", frames=3)


def test_body_proportions_vary() -> None:
    heights = []
    for seed in range(12):
        m = clip("wave", seed=seed)
        heights.append(m.metadata["style"]["heights_m"][0])
        assert 1.55 <= heights[-1] <= 1.90
    assert np.ptp(heights) > 0.1
    a = bone_lengths(clip("walk", seed=1).joints)[0, 0]
    b = bone_lengths(clip("walk", seed=2).joints)[0, 0]
    assert not np.allclose(a, b, atol=1e-3)


# --- determinism ------------------------------------------------------------------------


def test_deterministic_by_seed() -> None:
    for action, persons in (("walk", 1), ("push", 2), ("brawl", 3)):
        a, b, c = clip(action, persons, 5), clip(action, persons, 5), clip(action, persons, 6)
        np.testing.assert_array_equal(a.joints, b.joints)
        assert a.metadata == b.metadata
        assert a.joints.shape != c.joints.shape or not np.allclose(a.joints, c.joints)


def test_synthetic_clips() -> None:
    clips, labels, names = synthetic_clips(2, clips_per_action=2, seed=3)
    assert names == TWO_PERSON_ACTIONS
    assert labels.dtype == np.int64 and labels.shape == (2 * len(names),)
    assert np.array_equal(np.bincount(labels), np.full(len(names), 2))
    for m, label in zip(clips, labels, strict=True):
        assert m.action == names[label] and m.num_persons == 2
    # each clip has its own generator: regenerable alone, independent of order
    index = int(np.flatnonzero(labels == 4)[1])
    alone = synthesize(names[4], 2, np.random.default_rng((3, 4, 1)))
    np.testing.assert_array_equal(clips[index].joints, alone.joints)
    again, labels2, _ = synthetic_clips(2, clips_per_action=2, seed=3)
    assert all(np.array_equal(x.joints, y.joints) for x, y in zip(clips, again, strict=True))
    other, _, _ = synthetic_clips(2, clips_per_action=2, seed=4)
    assert not np.array_equal(clips[0].joints, other[0].joints)
    group, group_labels, group_names = synthetic_clips(4, clips_per_action=1)
    assert group_names == GROUP_ACTIONS and len(group) == len(GROUP_ACTIONS)
    assert all(m.num_persons == 4 for m in group)


# --- physics and semantics --------------------------------------------------------------


@pytest.mark.parametrize(
    ("action", "persons"),
    [("wave", 1), ("bow", 1), ("squat", 1), ("punch", 1), ("kick", 1), ("sit_down", 1),
     ("turn", 1), ("walk", 1), ("handshake", 2), ("bow_to_each_other", 2)],
)  # fmt: skip
def test_feet_on_the_ground(action: str, persons: int) -> None:
    for seed in range(4):
        low = lowest_foot(clip(action, persons, seed))
        assert np.abs(low).max() < 0.03, f"{action} seed {seed}: feet off the ground"


def test_jump_and_run_leave_the_ground() -> None:
    for seed in range(4):
        jump = lowest_foot(clip("jump", seed=seed))[0]
        assert jump.max() > 0.08
        assert np.abs(jump[0]) < 0.03  # starts standing
        run = lowest_foot(clip("run", seed=seed))[0]
        assert run.max() > 0.02


def mean_over_seeds(action: str, fn, seeds=range(4), persons: int = 1) -> float:
    return float(np.mean([fn(clip(action, persons, s)) for s in seeds]))


def test_actions_are_different() -> None:
    def top_wrist(m: Motion) -> float:
        return float(m.joints[0, :, WRISTS, 1].max(0).mean())

    def travel(m: Motion) -> float:
        root = m.joints[0, :, ROOT]
        return float(np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]]))

    assert mean_over_seeds("wave", top_wrist) > mean_over_seeds("walk", top_wrist) + 0.2
    assert mean_over_seeds("walk", travel) > 1.0
    assert mean_over_seeds("run", travel) > 2 * mean_over_seeds("walk", travel)
    for still in ("wave", "punch", "bow", "squat"):
        assert mean_over_seeds(still, travel) < 0.15, still
    for seed in range(3):
        squat = clip("squat", seed=seed).joints[0, :, ROOT, 1]
        assert squat.min() < 0.75 * squat[0]
        sit = clip("sit_down", seed=seed).joints[0, :, ROOT, 1]
        assert sit[-1] < sit[0] - 0.3 and sit[-1] > 0.35  # on a seat, not on the floor
        bow = clip("bow", seed=seed).joints[0, :, HEAD, 1]
        assert bow.min() < bow[0] - 0.15
        turn = heading_deg(clip("turn", seed=seed))
        assert abs(turn[-1] - turn[0]) > 70
        walk = heading_deg(clip("walk", seed=seed))
        assert np.ptp(walk) < 60


# --- interactions -----------------------------------------------------------------------


@pytest.mark.parametrize("action", TWO_PERSON_ACTIONS)
def test_partners_start_apart(action: str) -> None:
    for seed in range(4):
        root = clip(action, 2, seed).joints[:, 0, ROOT]
        gap = float(np.linalg.norm(root[0, [0, 2]] - root[1, [0, 2]]))
        assert 0.4 <= gap <= 3.0, f"{action} seed {seed}: partners {gap:.2f} m apart"


@pytest.mark.parametrize("action", ["handshake", "high_five"])
def test_hands_meet(action: str) -> None:
    for seed in range(6):
        j = clip(action, 2, seed).joints
        gap = np.linalg.norm(j[0, :, HANDS_RIGHT] - j[1, :, HANDS_RIGHT], axis=-1)
        assert gap[0] > 0.3 and gap.min() < 0.15, f"{action} seed {seed}"


def test_interacting_partners_face_each_other() -> None:
    for action in ("handshake", "push", "hug", "kick_partner"):
        m = clip(action, 2, 1)
        root = m.joints[:, 0, ROOT]
        towards = np.degrees(np.arctan2(*(root[1] - root[0])[[0, 2]]))
        facing = heading_deg(m)[0]
        assert abs((facing - towards + 180) % 360 - 180) < 30, action


def test_push_partner_staggers_back() -> None:
    for seed in range(3):
        j = clip("push", 2, seed).joints
        pushed = np.linalg.norm(j[1, -1, ROOT, [0, 2]] - j[1, 0, ROOT, [0, 2]])
        assert pushed > 0.3
        gap = np.linalg.norm(j[0, :, ROOT, [0, 2]] - j[1, :, ROOT, [0, 2]], axis=0)
        assert gap[-1] > gap.min() + 0.2


def test_follow_keeps_behind() -> None:
    for seed in range(3):
        j = clip("follow", 2, seed).joints
        travel = j[:, -1, ROOT, [0, 2]] - j[:, 0, ROOT, [0, 2]]
        assert np.all(np.linalg.norm(travel, axis=1) > 0.8)
        direction = travel[0] / np.linalg.norm(travel[0])
        lead = (j[0, :, ROOT, [0, 2]] - j[1, :, ROOT, [0, 2]]).T @ direction
        assert np.all(lead > 0.5)  # the follower stays behind the leader


@pytest.mark.parametrize("persons", [3, 4, 5])
def test_group_actions(persons: int) -> None:
    for action in GROUP_ACTIONS:
        m = clip(action, persons, persons)
        assert m.num_persons == persons
        # everyone moves; nobody stands on top of anybody else
        root = m.joints[:, :, ROOT][:, :, [0, 2]]
        pair = np.linalg.norm(root[:, None] - root[None], axis=-1)
        pair[np.arange(persons), np.arange(persons)] = np.inf
        assert pair.min() > 0.25, action


# --- errors -----------------------------------------------------------------------------


def test_bad_arguments() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="unknown synthetic action 'fly'.*walk"):
        synthesize("fly", 1, rng)
    with pytest.raises(ValueError, match="'hug' needs 2 persons.*walk"):
        synthesize("hug", 1, rng)
    with pytest.raises(ValueError, match="'brawl' needs 3-5 persons"):
        synthesize("brawl", 2, rng)
    with pytest.raises(ValueError, match="1, 2 or 3-5"):
        synthesize("walk", 7, rng)
    with pytest.raises(ValueError, match="1, 2 or 3-5"):
        synthetic_clips(0)
    with pytest.raises(ValueError, match="clips_per_action"):
        synthetic_clips(1, clips_per_action=-1)


def test_synthetic_clip_is_the_data_sets_clip_at_that_place():
    from core.data.synthetic import synthetic_clip, synthetic_clips

    clips, labels, names = synthetic_clips(2, clips_per_action=3, seed=4)
    position = int(np.flatnonzero(labels == names.index("hug"))[2])
    clip = synthetic_clip("hug", 2, 2, seed=4)
    np.testing.assert_array_equal(clip.joints, clips[position].joints)
    assert clip.metadata["source"] == "synthetic" and clip.metadata["index"] == 2
    with pytest.raises(ValueError, match="has no action 'walk'"):
        synthetic_clip("walk", 2, 0)
    with pytest.raises(ValueError, match="non-negative integer"):
        synthetic_clip("hug", 2, -1)


# Values of clips made by the single-module synthetic.py before it became a package (checked
# bit for bit then); they change only if the choreography does.
PINNED_CLIPS = [
    # (action, persons, index), shape, sum of |joints|, person 0's hand at the last frame
    (("walk", 1, 0), (1, 111, 25, 3), 8788.665900147404, (-1.201911, 0.855963, 1.396708)),
    (("sit_down", 1, 5), (1, 87, 25, 3), 3494.9602783183, (-0.605264, 0.435503, 0.031396)),
    (("hug", 2, 3), (2, 109, 25, 3), 9308.273604620572, (-0.054003, 1.288692, 0.548223)),
    (("kick_partner", 2, 0), (2, 83, 25, 3), 9709.000461089818, (-0.799439, 0.845583, 0.592691)),
    (("brawl", 4, 1), (4, 116, 25, 3), 29747.044932583914, (-0.944529, 1.385392, 1.014851)),
    (("gather", 5, 2), (5, 102, 25, 3), 36481.950977883804, (-1.532237, 0.695763, -0.767572)),
]


@pytest.mark.parametrize(("key", "shape", "total", "hand"), PINNED_CLIPS)
def test_pinned_clips_do_not_change(key, shape, total, hand) -> None:
    from core.data.synthetic import synthetic_clip

    joints = synthetic_clip(*key).joints.astype(np.float64)
    assert joints.shape == shape
    np.testing.assert_allclose(np.abs(joints).sum(), total, rtol=1e-7)
    np.testing.assert_allclose(joints[-1, shape[1] // 2, NTU25.index("HandRight")], hand, atol=2e-6)
