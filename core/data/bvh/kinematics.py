"""`BVHData` → joint positions in file units (forward kinematics of the channels), the
figure's height, the inferred unit scale and the up-axis conversion."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from core.data.bvh.parser import BVHData, BVHError
from core.geometry import AXIS_INDEX, euler_to_matrix

# Metres per file unit that `infer_unit_scale` chooses from.
UNIT_CANDIDATES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu": 0.056444,
}
TYPICAL_HEIGHT_M = 1.65


def bvh_positions(bvh: BVHData, nodes: Sequence[int] | None = None) -> np.ndarray:
    """Forward kinematics: ``(frames, len(nodes), 3)`` positions in file units.

    Args:
        nodes: which nodes to return (default: all, End Sites included).
    """
    with np.errstate(all="ignore"):  # huge (finite) values overflow to inf: callers check
        return _positions(bvh, nodes)


def _positions(bvh: BVHData, nodes: Sequence[int] | None) -> np.ndarray:
    frames = bvh.num_frames
    n = len(bvh.names)
    needed_rot = [False] * n
    for p in bvh.parents:
        if p >= 0:
            needed_rot[p] = True
    world_rot: list[np.ndarray | None] = [None] * n
    world_pos: list[np.ndarray] = [np.empty(0)] * n
    for j in range(n):  # depth-first order: parents come first
        chans = bvh.channels[j]
        values = bvh.node_motion(j)
        translation: np.ndarray = bvh.offsets[j]
        if any(c.endswith("position") for c in chans):
            translation = np.repeat(bvh.offsets[j][None], frames, axis=0)
        rot_cols, rot_axes = [], ""
        for col, c in enumerate(chans):
            if c.endswith("position"):
                translation[:, AXIS_INDEX[c[0]]] = values[:, col]
            else:
                rot_cols.append(col)
                rot_axes += c[0]
        p = bvh.parents[j]
        if p < 0:
            pos = np.broadcast_to(translation, (frames, 3)).astype(np.float64, copy=True)
            parent_rot = None
        else:
            parent_rot = world_rot[p]
            if parent_rot is None:
                pos = world_pos[p] + translation
            elif translation.ndim == 1:
                pos = world_pos[p] + parent_rot @ translation
            else:
                pos = world_pos[p] + np.einsum("tij,tj->ti", parent_rot, translation)
        world_pos[j] = pos
        if needed_rot[j]:
            if rot_axes:
                local = euler_to_matrix(values[:, rot_cols], rot_axes)
                world_rot[j] = local if parent_rot is None else parent_rot @ local
            else:
                world_rot[j] = parent_rot
    selected = range(n) if nodes is None else nodes
    if len(selected) == 0:
        return np.zeros((frames, 0, 3))
    return np.stack([world_pos[j] for j in selected], axis=1)


def figure_height(positions: np.ndarray, up: int = 1) -> float:
    """Largest extent along axis ``up`` over frames of ``(..., frames, joints, 3)``."""
    if positions.size == 0:
        return 0.0
    coord = positions[..., up]
    return float((coord.max(axis=-1) - coord.min(axis=-1)).max())


def infer_unit_scale(height: float, source: str = "<string>") -> float:
    """Metres per file unit from a figure height in file units (see the module notes)."""
    if not (math.isfinite(height) and height > 0):
        raise BVHError(
            f"{source}: cannot infer the file's units (the figure has no height along the up "
            "axis); pass unit_scale (metres per file unit)"
        )
    return min(UNIT_CANDIDATES.values(), key=lambda s: abs(math.log(height * s / TYPICAL_HEIGHT_M)))


def to_y_up(positions: np.ndarray, up_axis: str) -> np.ndarray:
    """``(..., 3)`` positions with up axis ``"y"`` or ``"z"`` → Y up (``(x, z, -y)``)."""
    up = up_axis.lower()
    if up == "y":
        return positions
    if up == "z":
        return np.stack([positions[..., 0], positions[..., 2], -positions[..., 1]], axis=-1)
    raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
