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
query's own class; `nearest_training_clip` also says which clip, window and person order
it was (the app shows it beside the query); `memorisation_summary` compares generated samples with held-out real
clips: median and 5th percentile of each, and ``ratio`` = median generated / median real.
A generator that returns its training clips has a ratio near 0; one that generalises like
the real data has a ratio near 1 or above.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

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


def canonical_transform(joints: np.ndarray, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """``(shift (3,), rotation (3, 3))`` of the canonical frame of a ``(P, T, J, 3)`` clip:
    ``canonical(joints) = (joints - shift) @ rotation.T``."""
    x = np.asarray(joints, dtype=np.float64)
    root = x[0, 0, 0]
    shift = np.array([root[0], 0.0, root[2]])
    hips = _hip_joints(skeleton)
    if hips is None:
        return shift, np.eye(3)
    across = x[0, 0, hips[1]] - x[0, 0, hips[0]]
    angle = np.arctan2(across[2], across[0])  # heading of the hip line in the x-z plane
    c, s = np.cos(angle), np.sin(angle)
    # rotation about y by +angle maps the direction (cos a, 0, sin a) onto +x
    return shift, np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def canonical(joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """``(P, T, J, 3)`` → the same clip in the canonical frame (float64)."""
    shift, rotation = canonical_transform(joints, skeleton)
    return (np.asarray(joints, dtype=np.float64) - shift) @ rotation.T


def _window_starts(total: int, frames: int, stride: int) -> list[int]:
    """First frames of the ``frames``-long windows of a ``total``-frame clip (the last one
    ends with the clip); none when the clip is shorter."""
    if total < frames:
        return []
    starts = list(range(0, total - frames + 1, stride))
    if starts[-1] != total - frames:
        starts.append(total - frames)
    return starts


def _windows(joints: np.ndarray, frames: int, stride: int, skeleton: Skeleton) -> np.ndarray:
    """Canonical ``frames``-long windows of a clip: ``(W, P, frames, J, 3)``."""
    starts = _window_starts(joints.shape[1], frames, stride)
    if not starts:
        return np.empty((0, *joints.shape[:1], frames, *joints.shape[2:]))
    return np.stack([canonical(joints[:, s : s + frames], skeleton) for s in starts])


def _person_orders(persons: int) -> list[tuple[int, ...]]:
    """The person orders tried: all of them up to `MAX_PERMUTED_PERSONS`, else the given."""
    if persons <= MAX_PERMUTED_PERSONS:
        return list(itertools.permutations(range(persons)))
    return [tuple(range(persons))]


def _candidates(clip: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """The query in each person order, each re-canonicalised (the canonical frame follows
    person 0): ``(orders, P, T, J, 3)``."""
    return np.stack([canonical(clip[list(order)], skeleton) for order in _person_orders(len(clip))])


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
        errors = _mean_joint_error(torch.from_numpy(_candidates(clip, skeleton)), windows)
        distances[i] = float(errors.min())
    return distances


@dataclass(frozen=True)
class NearestClip:
    """The training clip nearest to a query: ``training[index]``, frames ``start ..
    start + T - 1``, matched with the query's persons in ``order``; ``distance`` in metres
    (the value `nearest_training_distances` gives)."""

    index: int
    start: int
    order: tuple[int, ...]
    distance: float


def nearest_training_clip(
    query: np.ndarray,
    training: Sequence[np.ndarray],
    skeleton: Skeleton,
    stride: int = 5,
) -> NearestClip:
    """The nearest of ``training`` (clips ``(P, T_i, J, 3)``, all of the query's class) to
    the query ``(P, T, J, 3)``, as in `nearest_training_distances`."""
    query = np.asarray(query)
    persons, frames = query.shape[0], query.shape[1]
    if stride < 1:
        raise MemorisationError(f"stride must be ≥ 1, got {stride}")
    candidates = torch.from_numpy(_candidates(query, skeleton))
    orders = _person_orders(persons)
    best: NearestClip | None = None
    for index, clip in enumerate(training):
        clip = np.asarray(clip)
        if clip.shape[0] != persons:
            raise MemorisationError(
                f"the query has {persons} person(s), training clip {index} {clip.shape[0]}"
            )
        windows = _windows(clip, frames, stride, skeleton)
        if not len(windows):
            continue
        errors = _mean_joint_error(candidates, torch.from_numpy(windows))  # (orders, W)
        flat = int(errors.argmin())
        order, window = divmod(flat, errors.shape[1])
        distance = float(errors.flatten()[flat])
        if best is None or distance < best.distance:
            start = _window_starts(clip.shape[1], frames, stride)[window]
            best = NearestClip(index, start, orders[order], distance)
    if best is None:
        raise MemorisationError(f"no training clip has {frames} frames or more")
    return best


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
