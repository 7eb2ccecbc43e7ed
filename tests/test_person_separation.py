"""The closest pair of persons: against a direct computation, a generator that duplicates
a person told apart from real two-person clips, the report line and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from core.data.dataset import synthetic_dataset
from core.evaluation import report_markdown, separation_check
from core.person_separation import SeparationError, closest_pair_distances, separation_summary
from core.recognition import clip_windows


def test_distances_match_a_direct_computation():
    rng = np.random.default_rng(0)
    clips = rng.normal(size=(3, 3, 5, 4, 3))  # 3 clips, 3 persons, 5 frames, 4 joints
    expected = []
    for clip in clips:
        per_frame = []
        for t in range(5):
            pair = [
                np.mean([np.linalg.norm(clip[a, t, j] - clip[b, t, j]) for j in range(4)])
                for a, b in ((0, 1), (0, 2), (1, 2))
            ]
            per_frame.append(min(pair))
        expected.append(np.mean(per_frame))
    np.testing.assert_allclose(closest_pair_distances(clips), expected, rtol=1e-12)


def test_a_person_shifted_by_a_fixed_offset_is_that_far_away():
    person = np.random.default_rng(1).normal(size=(1, 1, 6, 5, 3))
    offset = np.array([0.3, 0.0, 0.4])  # 0.5 m
    far = np.concatenate([person, person + offset, person + 10 * offset], axis=1)
    assert closest_pair_distances(far)[0] == pytest.approx(0.5)


@pytest.fixture(scope="module")
def two_person_windows():
    data = synthetic_dataset(2, clips_per_action=2, seed=1)
    windows, _, _ = clip_windows(data, 60)
    return data, windows


def test_a_generator_that_duplicates_a_person_has_a_ratio_near_zero(two_person_windows):
    data, windows = two_person_windows
    duplicated = windows.clone()
    duplicated[:, 1] = duplicated[:, 0]  # the second person drawn on the first
    copying = separation_check(data, duplicated, windows)
    assert copying["generated_median_m"] < 1e-6 and copying["ratio"] < 1e-6
    honest = separation_check(data, windows.flip(0), windows)
    assert honest["ratio"] == pytest.approx(1.0)
    assert honest["real_median_m"] > 0.1  # real partners stand apart
    assert honest["generated_clips"] == honest["real_clips"] == len(windows)
    report = {
        "generator": "g", "recognizer": "r", "dataset": "d", "persons": 2, "per_class": 2,
        "frames": 60, "seed": 0, "class_names": [], "sizes": {"generated": 0, "real_samples": 0,
        "real_statistics": 0}, "separation": copying,
        **{part: {"accuracy": 0.5, "fid_w": 1.0, "fid_m": 1.0, "fid_a": None, "per_class": {},
                  "diversity": {"mean": 1.0, "half_width": 0.1},
                  "multimodality": {"mean": 1.0, "half_width": 0.1}}
           for part in ("generated", "real")},
    }  # fmt: skip
    line = [t for t in report_markdown(report).splitlines() if t.startswith("Closest pair")]
    assert line and "generated median 0.000" in line[0] and "ratio 0.00" in line[0]


def test_bad_input_is_refused():
    with pytest.raises(SeparationError, match="1 person"):
        closest_pair_distances(np.zeros((2, 1, 4, 3, 3)))
    with pytest.raises(SeparationError, match=r"\(n, persons, frames, joints, 3\)"):
        closest_pair_distances(np.zeros((2, 4, 3, 3)))
    with pytest.raises(SeparationError, match="no generated or no real"):
        separation_summary(np.array([]), np.array([1.0]))
    assert separation_summary(np.ones(3), np.zeros(3))["ratio"] is None
