"""Do a multi-person generator's persons stand apart? The closest pair of persons per clip.

The recogniser metrics cannot see two persons drawn on top of each other: a group
recogniser still tells a fight from a gathering, and FID^a max-pools per-person features,
so a duplicated person leaves it unchanged. This check measures it directly. For a clip
``(P, T, J, 3)`` the distance of persons ``a`` and ``b`` at frame ``t`` is their mean
per-joint position distance (metres); the clip's *closest-pair distance* is, over frames,
the mean of the smallest such distance among all pairs (`limb_closest_pair_distances`
takes the network's limb windows and turns them into joints first). `separation_summary`
compares generated clips with real ones: median and 5th percentile of each and ``ratio`` =
median generated / median real. A generator that duplicates a person has a ratio near 0;
one whose persons keep real distances has a ratio near 1.
"""

from __future__ import annotations

import itertools

import numpy as np
import torch

from core.representations import limbs_to_joints
from core.skeleton import Skeleton


class SeparationError(ValueError):
    """Clips that have no pair of persons to compare, or a wrong shape."""


def closest_pair_distances(joints: np.ndarray) -> np.ndarray:
    """``(n, P, T, J, 3)`` joint positions (P ≥ 2) → ``(n,)`` closest-pair distances (m)."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 5 or joints.shape[-1] != 3:
        raise SeparationError(f"clips must be (n, persons, frames, joints, 3), got {joints.shape}")
    persons = joints.shape[1]
    if persons < 2:
        raise SeparationError(f"clips have {persons} person(s): no pair to compare")
    pairs = [
        np.linalg.norm(joints[:, a] - joints[:, b], axis=-1).mean(-1)  # (n, T)
        for a, b in itertools.combinations(range(persons), 2)
    ]
    return np.stack(pairs).min(axis=0).mean(axis=-1)


def limb_closest_pair_distances(
    limbs: torch.Tensor, bone_lengths: torch.Tensor, skeleton: Skeleton
) -> np.ndarray:
    """`closest_pair_distances` of ``(n, P, T, V, 3)`` limb windows, turned into joints
    with ``bone_lengths``."""
    return closest_pair_distances(limbs_to_joints(limbs.float(), bone_lengths, skeleton).numpy())


def separation_summary(generated: np.ndarray, real: np.ndarray) -> dict:
    """Median and 5th percentile of generated and real ``(n,)`` closest-pair distances,
    their ratio of medians (None when the real median is 0) and the counts. JSON-able."""
    generated, real = np.asarray(generated, np.float64), np.asarray(real, np.float64)
    if generated.size == 0 or real.size == 0:
        raise SeparationError("no generated or no real clips to compare")
    real_median = float(np.median(real))
    generated_median = float(np.median(generated))
    return {
        "generated_median_m": generated_median,
        "generated_p5_m": float(np.percentile(generated, 5)),
        "real_median_m": real_median,
        "real_p5_m": float(np.percentile(real, 5)),
        "ratio": generated_median / real_median if real_median > 0 else None,
        "generated_clips": int(generated.size),
        "real_clips": int(real.size),
    }
