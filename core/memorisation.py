"""Does a generator copy its training clips? Distances to the nearest training clip.

Every clip is first put in a canonical frame: the root of person 0 at the first frame is
moved to the origin of the ground plane (x, z; height kept) and the scene is turned about
the vertical axis so that person 0's hip line (the root's first left child → first right
child) points along +x at the first frame. The distance of a query clip ``(P, T, J, 3)`` to a
training clip is the smallest mean per-joint position error (metres, over persons, frames
and joints) against any canonical ``T``-frame window of it (windows every ``stride``
frames), taking the best order of the persons for up to `MAX_PERMUTED_PERSONS` persons and
the given order beyond.

`nearest_training_distances` gives that distance to the nearest training clip of the
query's own class; `memorisation_summary` compares generated samples with held-out real
clips: median and 5th percentile of each, and ``ratio`` = median generated / median real.
A generator that returns its training clips has a ratio near 0; one that generalises like
the real data has a ratio near 1 or above.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import torch

from core.skeleton import Skeleton

MAX_PERMUTED_PERSONS = 3


class MemorisationError(ValueError):
    """Clips that cannot be compared (no training clip of a class, too short, shapes)."""


def _hip_joints(skeleton: Skeleton) -> tuple[int, int] | None:
    children = [j for j, p in enumerate(skeleton.parents) if p == 0]
    left = [j for j in children if j in skeleton.left_joints]
    right = [j for j in children if j in skeleton.right_joints]
    return (left[0], right[0]) if left and right else None


def canonical(joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """``(P, T, J, 3)`` → the same clip in the canonical frame (float64)."""
    x = np.asarray(joints, dtype=np.float64)
    root = x[0, 0, 0]
    x = x - np.array([root[0], 0.0, root[2]])
    hips = _hip_joints(skeleton)
    if hips is None:
        return x
    across = x[0, 0, hips[1]] - x[0, 0, hips[0]]
    angle = np.arctan2(across[2], across[0])  # heading of the hip line in the x-z plane
    c, s = np.cos(angle), np.sin(angle)
    # rotation about y by +angle maps the direction (cos a, 0, sin a) onto +x
    rotation = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return x @ rotation.T


def _windows(joints: np.ndarray, frames: int, stride: int, skeleton: Skeleton) -> np.ndarray:
    """Canonical ``frames``-long windows of a clip: ``(W, P, frames, J, 3)``."""
    total = joints.shape[1]
    if total < frames:
        return np.empty((0, *joints.shape[:1], frames, *joints.shape[2:]))
    starts = list(range(0, total - frames + 1, stride))
    if starts[-1] != total - frames:
        starts.append(total - frames)
    return np.stack([canonical(joints[:, s : s + frames], skeleton) for s in starts])


def _mean_joint_error(queries: torch.Tensor, windows: torch.Tensor) -> torch.Tensor:
    """``(Q, P, T, J, 3)`` × ``(W, P, T, J, 3)`` → ``(Q, W)`` mean per-joint errors."""
    q = queries.flatten(1, 3)  # (Q, points, 3)
    w = windows.flatten(1, 3)
    out = torch.empty(q.shape[0], w.shape[0], dtype=q.dtype)
    for i in range(q.shape[0]):
        out[i] = (w - q[i]).norm(dim=-1).mean(-1)
    return out


def nearest_training_distances(
    queries: Sequence[np.ndarray],
    query_labels: Sequence[int],
    training: Sequence[np.ndarray],
    training_labels: Sequence[int],
    skeleton: Skeleton,
    stride: int = 5,
) -> np.ndarray:
    """``(n,)`` distances (metres) of each query clip ``(P, T, J, 3)`` to the nearest
    training clip ``(P, T_i, J, 3)`` of its class (see the module docstring)."""
    if len(queries) != len(query_labels) or len(training) != len(training_labels):
        raise MemorisationError("each clip needs one label")
    if stride < 1:
        raise MemorisationError(f"stride must be ≥ 1, got {stride}")
    distances = np.empty(len(queries))
    by_class: dict[tuple[int, int], torch.Tensor] = {}
    for i, (clip, label) in enumerate(zip(queries, query_labels, strict=True)):
        clip = np.asarray(clip)
        persons, frames = clip.shape[0], clip.shape[1]
        key = (int(label), frames)
        if key not in by_class:
            parts = [
                _windows(np.asarray(t), frames, stride, skeleton)
                for t, t_label in zip(training, training_labels, strict=True)
                if int(t_label) == int(label)
            ]
            parts = [p for p in parts if len(p)]
            if not parts:
                raise MemorisationError(
                    f"no training clip of class {label} has {frames} frames or more"
                )
            by_class[key] = torch.from_numpy(np.concatenate(parts))
        windows = by_class[key]
        if windows.shape[1] != persons:
            raise MemorisationError(
                f"query {i} has {persons} person(s), the training clips {windows.shape[1]}"
            )
        orders = (
            itertools.permutations(range(persons))
            if persons <= MAX_PERMUTED_PERSONS
            else [tuple(range(persons))]
        )
        # the canonical frame follows person 0, so each order is re-canonicalised
        candidates = np.stack([canonical(clip[list(order)], skeleton) for order in orders])
        errors = _mean_joint_error(torch.from_numpy(candidates), windows)
        distances[i] = float(errors.min())
    return distances


def memorisation_summary(generated: np.ndarray, real: np.ndarray) -> dict[str, float]:
    """Median and 5th percentile of generated and held-out real nearest-clip distances,
    and ``ratio`` = median generated / median real (None when the real median is 0)."""
    generated, real = np.asarray(generated, float), np.asarray(real, float)
    if not len(generated) or not len(real):
        raise MemorisationError("need generated and real distances")
    real_median = float(np.median(real))
    return {
        "generated_median_m": float(np.median(generated)),
        "generated_p5_m": float(np.percentile(generated, 5)),
        "real_median_m": real_median,
        "real_p5_m": float(np.percentile(real, 5)),
        "ratio": float(np.median(generated)) / real_median if real_median > 0 else None,
    }
