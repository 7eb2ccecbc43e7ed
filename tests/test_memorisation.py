"""Nearest-training-clip distances: invariance, an independent computation, and a copying
generator told apart from real data."""

from __future__ import annotations

import numpy as np
import pytest

from core.data.synthetic import synthetic_clips
from core.memorisation import (
    MemorisationError,
    canonical,
    memorisation_summary,
    nearest_training_distances,
)
from core.skeleton import NTU25


def _turned(joints: np.ndarray, yaw: float, shift) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return joints @ r.T + np.asarray(shift)


@pytest.fixture(scope="module")
def data():
    train, train_labels, _ = synthetic_clips(1, clips_per_action=4, seed=0)
    held, held_labels, _ = synthetic_clips(1, clips_per_action=2, seed=1)
    return [m.joints for m in train], train_labels, [m.joints for m in held], held_labels


def test_canonical_frame_ignores_heading_and_ground_position(data):
    clip = data[0][0]
    moved = _turned(clip, 1.1, [3.0, 0.0, -2.0])
    np.testing.assert_allclose(canonical(moved, NTU25), canonical(clip, NTU25), atol=1e-5)
    c = canonical(clip, NTU25)
    assert abs(c[0, 0, 0, 0]) < 1e-9 and abs(c[0, 0, 0, 2]) < 1e-9
    across = c[0, 0, 16] - c[0, 0, 12]  # right hip - left hip along +x
    assert across[0] > 0 and abs(across[2]) < 1e-9


def test_distance_matches_a_direct_computation(data):
    train, labels, held, held_labels = data
    query = held[0][:, :40]
    label = held_labels[0]
    expected = np.inf
    for clip, lab in zip(train, labels, strict=True):
        if lab != label:
            continue
        for start in range(clip.shape[1] - 40 + 1):  # stride 1: every window
            window = canonical(clip[:, start : start + 40], NTU25)
            error = np.linalg.norm(window - canonical(query, NTU25), axis=-1).mean()
            expected = min(expected, error)
    got = nearest_training_distances([query], [label], train, labels, NTU25, stride=1)
    assert got[0] == pytest.approx(expected, rel=1e-9)


def test_a_copying_generator_has_a_much_lower_ratio_than_real_clips(data):
    train, labels, held, held_labels = data
    rng = np.random.default_rng(0)
    copies, copy_labels = [], []
    for clip, lab in zip(train, labels, strict=True):
        start = int(rng.integers(0, clip.shape[1] - 40 + 1))
        window = clip[:, start : start + 40]
        copies.append(_turned(window, float(rng.uniform(-3, 3)), [rng.normal(), 0, rng.normal()]))
        copy_labels.append(lab)
    real = [c[:, :40] for c in held]
    d_copy = nearest_training_distances(copies, copy_labels, train, labels, NTU25, stride=1)
    d_real = nearest_training_distances(real, held_labels, train, labels, NTU25, stride=1)
    copying = memorisation_summary(d_copy, d_real)
    assert copying["generated_median_m"] < 1e-4
    assert copying["ratio"] < 0.01
    honest = memorisation_summary(d_real, d_real)
    assert honest["ratio"] == pytest.approx(1.0)
    assert d_real.min() > 0.01  # held-out clips are not in the training set


def test_person_order_does_not_matter_for_pairs():
    clips, labels, _ = synthetic_clips(2, clips_per_action=1, seed=0)
    train = [m.joints for m in clips]
    swapped = train[0][::-1, :30].copy()
    d = nearest_training_distances([swapped], [labels[0]], train, labels, NTU25, stride=1)
    assert d[0] < 1e-6


def test_bad_input_is_refused(data):
    train, labels, held, held_labels = data
    with pytest.raises(MemorisationError, match="no training clip of class 99"):
        nearest_training_distances([held[0][:, :30]], [99], train, labels, NTU25)
    with pytest.raises(MemorisationError, match="one label"):
        nearest_training_distances([held[0]], [], train, labels, NTU25)
    with pytest.raises(MemorisationError, match="need generated"):
        memorisation_summary([], [1.0])
