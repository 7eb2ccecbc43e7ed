"""Rotations, forward kinematics and time resampling: the project's geometry in one place.

* Torch rotations (any leading batch shape, differentiable): matrix ↔ 6D ↔ quaternion ↔
  axis-angle. 6D is the first two columns of the rotation matrix, ``(..., 6) = [R[:, 0],
  R[:, 1]]``, mapped back by Gram–Schmidt. Quaternions are (w, x, y, z).
* NumPy rotations (float64): rotations about one axis, Euler angles in any axis order
  (``R = R_order[0] @ R_order[1] @ ...``, intrinsic, as BVH composes them), axis-angle ↔
  quaternion, slerp, the swing taking one direction to another, and the least-squares
  (Kabsch) rotation between two point sets.
* Up axes: the rotations that take a Y/Z-up (or down) frame to Y up, and the detection of
  the up axis from body-up vectors.
* Forward kinematics: joint positions from local rotations and rest offsets (torch).
* Resampling onto a new frame rate: joint positions linearly, joint rotations by slerp.

Readers (`core.data`), representations and writers (`core.export`) all use these functions.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from core.skeleton import Skeleton

AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}

# --- torch rotations ---------------------------------------------------------------------


def matrix_to_rot6d(matrix: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` → ``(..., 6)``."""
    return torch.cat([matrix[..., :, 0], matrix[..., :, 1]], dim=-1)


def rot6d_to_matrix(rot6d: torch.Tensor) -> torch.Tensor:
    """``(..., 6)`` → ``(..., 3, 3)`` by Gram–Schmidt on the two columns."""
    a, b = rot6d[..., :3], rot6d[..., 3:]
    x = F.normalize(a, dim=-1)
    y = F.normalize(b - (x * b).sum(-1, keepdim=True) * x, dim=-1)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def normalize_rot6d(rot6d: torch.Tensor) -> torch.Tensor:
    """Project an arbitrary ``(..., 6)`` onto a valid 6D rotation."""
    return matrix_to_rot6d(rot6d_to_matrix(rot6d))


def axis_angle_to_matrix(axis_angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, ``(..., 3)`` → ``(..., 3, 3)``; stable near zero angle."""
    angle = axis_angle.norm(dim=-1, keepdim=True)
    small = angle < 1e-8
    safe = torch.where(small, torch.ones_like(angle), angle)
    axis = axis_angle / safe
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*x.shape, 3, 3)
    s = torch.sin(angle)[..., None]
    c = torch.cos(angle)[..., None]
    eye = torch.eye(3, dtype=axis_angle.dtype, device=axis_angle.device).expand_as(k)
    rot = eye + s * k + (1 - c) * (k @ k)
    # First order for tiny angles: I + [v]x.
    vx, vy, vz = axis_angle.unbind(-1)
    kv = torch.stack([zero, -vz, vy, vz, zero, -vx, -vy, vx, zero], dim=-1).reshape(*x.shape, 3, 3)
    return torch.where(small[..., None], eye + kv, rot)


def matrix_to_quaternion(matrix: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` → unit quaternion ``(..., 4)`` as (w, x, y, z), w ≥ 0."""
    m = matrix
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate solutions; take the one with the largest denominator for stability.
    candidates = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2],
                         m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                         m[..., 1, 0] + m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1],
                         1 - m00 + m11 - m22, m[..., 2, 1] + m[..., 1, 2]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                         m[..., 2, 1] + m[..., 1, 2], 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )  # fmt: skip
    diag = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                        1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)  # fmt: skip
    best = diag.argmax(-1, keepdim=True)
    q = torch.gather(candidates, -2, best[..., None].expand(*best.shape, 4)).squeeze(-2)
    q = F.normalize(q, dim=-1)
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_to_axis_angle(quaternion: torch.Tensor) -> torch.Tensor:
    """``(..., 4)`` (w, x, y, z) → ``(..., 3)`` with angle in [0, π]."""
    q = torch.where(quaternion[..., :1] < 0, -quaternion, quaternion)
    xyz = q[..., 1:]
    sin_half = xyz.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sin_half, q[..., :1])
    small = sin_half < 1e-8
    scale = torch.where(small, 2.0 / q[..., :1].clamp_min(1e-8), angle / sin_half.clamp_min(1e-12))
    return xyz * scale


def matrix_to_axis_angle(matrix: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` → ``(..., 3)``."""
    return quaternion_to_axis_angle(matrix_to_quaternion(matrix))


# --- numpy rotations ---------------------------------------------------------------------


def axis_rotation(axis: str, radians) -> np.ndarray:
    """Rotation matrices about one coordinate axis, ``(...,)`` angles → ``(..., 3, 3)``."""
    radians = np.asarray(radians, dtype=np.float64)
    c, s = np.cos(radians), np.sin(radians)
    out = np.zeros(radians.shape + (3, 3))
    i = AXIS_INDEX[axis.upper()]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(degrees: np.ndarray, order: str) -> np.ndarray:
    """Euler angles → matrices: ``R = R_order[0] @ R_order[1] @ ...`` (intrinsic).

    Args:
        degrees: ``(..., len(order))`` angles in degrees, in the order of ``order``.
        order: axis letters, e.g. ``"ZXY"`` (any length; an empty order gives identities).
    """
    degrees = np.asarray(degrees, dtype=np.float64)
    rad = np.radians(degrees)
    out = None
    for n, axis in enumerate(order):
        r = axis_rotation(axis, rad[..., n])
        out = r if out is None else out @ r
    if out is None:
        return np.broadcast_to(np.eye(3), degrees.shape[:-1] + (3, 3)).copy()
    return out


def matrix_to_euler(matrix: np.ndarray, order: str) -> np.ndarray:
    """Inverse of `euler_to_matrix` for three distinct axes; ``(..., 3, 3)`` → ``(..., 3)``
    degrees.

    The middle angle lies in [-90°, 90°]; in gimbal lock the last angle is set to 0.
    """
    if len(order) != 3 or sorted(order.upper()) != ["X", "Y", "Z"]:
        raise ValueError(f"rotation order must be a permutation of XYZ, got {order!r}")
    m = np.asarray(matrix, dtype=np.float64)
    i, j, k = (AXIS_INDEX[a] for a in order.upper())
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = np.clip(sign * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    locked = np.abs(sb) > 1.0 - 1e-10
    if np.any(locked):
        # R = R_i(a) R_j(b) with c = 0: R_i(a) = R R_j(b)^T.
        ri = m[locked] @ np.swapaxes(axis_rotation(order[1], b[locked]), -1, -2)
        jj, kk = (i + 1) % 3, (i + 2) % 3
        a[locked] = np.arctan2(ri[..., kk, jj], ri[..., jj, jj])
        c[locked] = 0.0
    return np.degrees(np.stack([a, b, c], axis=-1))


def rotate(rotations: np.ndarray, vectors) -> np.ndarray:
    """``rotations (..., 3, 3)`` applied to ``vectors (..., 3)`` (either may broadcast)."""
    return np.einsum("...ij,...j->...i", rotations, np.asarray(vectors, float))


def axis_angle_to_quaternion_np(axis_angle: np.ndarray) -> np.ndarray:
    """``(..., 3)`` axis-angle → ``(..., 4)`` unit quaternions (w, x, y, z)."""
    angle = np.linalg.norm(axis_angle, axis=-1, keepdims=True)
    half = angle / 2
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-12), 0.5)
    return np.concatenate([np.cos(half), axis_angle * scale], axis=-1)


def quaternion_to_axis_angle_np(quaternion: np.ndarray) -> np.ndarray:
    """``(..., 4)`` (w, x, y, z) → ``(..., 3)`` axis-angle with angle in [0, π]."""
    q = np.where(quaternion[..., :1] < 0, -quaternion, quaternion)
    sin_half = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2 * np.arctan2(sin_half, q[..., :1])
    scale = np.where(sin_half > 1e-12, angle / np.maximum(sin_half, 1e-12), 2.0)
    return q[..., 1:] * scale


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions ``(..., 4)``, weights ``(...)`` in [0, 1]
    (the shorter arc)."""
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot).clip(0, 1)
    w = w[..., None]
    theta = np.arccos(dot)
    sin = np.sin(theta)
    near = sin < 1e-6
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1 - w, np.sin((1 - w) * theta) / safe)
    b = np.where(near, w, np.sin(w * theta) / safe)
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def swing_rotation(a: np.ndarray, b: np.ndarray, opposite_below: float = -1.0 + 1e-9) -> np.ndarray:
    """The smallest rotations taking unit vectors ``a`` to unit vectors ``b``.

    ``R = I + [a×b]ₓ + [a×b]ₓ² / (1 + a·b)``. Where ``a·b < opposite_below`` (b nearly
    opposite a) the result is a half turn about an axis perpendicular to ``a``: for one
    ``a`` of shape ``(3,)``, ``a`` × the coordinate axis least aligned with it; for a batch
    ``a (T, 3)``, ``a × X`` (``a × Z`` where ``a`` is along X).

    Args:
        a: ``(3,)`` or ``(T, 3)``; b: ``(T, 3)``.
    Returns:
        ``(T, 3, 3)``.
    """
    k = np.cross(a, b)
    c = b @ a if a.ndim == 1 else np.sum(a * b, axis=-1)
    kx = np.zeros(k.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2] = -k[..., 2], k[..., 1]
    kx[..., 1, 0], kx[..., 1, 2] = k[..., 2], -k[..., 0]
    kx[..., 2, 0], kx[..., 2, 1] = -k[..., 1], k[..., 0]
    opposite = c < opposite_below
    denom = np.where(opposite, 1.0, 1.0 + c)
    r = np.eye(3) + kx + (kx @ kx) / denom[..., None, None]
    if not np.any(opposite):
        return r
    if a.ndim == 1:
        n = _unit(np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))]))
        r[opposite] = 2.0 * np.outer(n, n) - np.eye(3)
    else:
        axis = np.cross(a[opposite], [1.0, 0.0, 0.0])
        weak = np.linalg.norm(axis, axis=-1) < 1e-6
        axis[weak] = np.cross(a[opposite][weak], [0.0, 0.0, 1.0])
        axis = axis / np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
        r[opposite] = 2.0 * axis[:, :, None] * axis[:, None, :] - np.eye(3)
    return r


def kabsch_rotation(rest: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotations ``R (T, 3, 3)`` minimising ``Σ_c |R rest_c - current_c|²`` (proper, det +1).

    Args:
        rest: ``(C, 3)`` points; current: ``(T, C, 3)`` the same points, rotated.
    """
    m = np.einsum("tci,cj->tij", current, rest)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


# --- up axes ------------------------------------------------------------------------------

# Proper rotations that take the named up axis to +Y.
UP_AXIS_TO_Y_UP = {
    "y": np.eye(3),
    "-y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),  # 180° about X
    "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),  # (x, y, z) → (x, z, -y)
    "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # (x, y, z) → (x, -z, y)
}


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """The ``(3, 3)`` rotation taking data with up axis ``up_axis`` (a key of
    `UP_AXIS_TO_Y_UP`) to Y up."""
    try:
        return UP_AXIS_TO_Y_UP[up_axis]
    except KeyError:
        raise ValueError(
            f"up axis must be one of {', '.join(UP_AXIS_TO_Y_UP)}, got {up_axis!r}"
        ) from None


def detect_up_axis(up_vectors: np.ndarray) -> str:
    """The axis (``y``, ``-y``, ``z``, ``-z``) along which ``(n, 3)`` body-up vectors (e.g.
    head − pelvis) point on average."""
    mean = np.asarray(up_vectors, dtype=np.float64).reshape(-1, 3).mean(0)
    axis = 1 if abs(mean[1]) >= abs(mean[2]) else 2
    name = "y" if axis == 1 else "z"
    return name if mean[axis] >= 0 else f"-{name}"


# --- forward kinematics ------------------------------------------------------------------


def forward_kinematics(
    local_rotations: torch.Tensor,
    rest_offsets: torch.Tensor,
    root_translation: torch.Tensor,
    skeleton: Skeleton,
) -> torch.Tensor:
    """Joint positions from local rotations.

    Args:
        local_rotations: ``(..., J, 3, 3)`` rotation of each joint relative to its parent.
        rest_offsets: ``(J, 3)`` offset of each joint from its parent in the rest pose.
        root_translation: ``(..., 3)`` world position of the root joint.
    Returns:
        ``(..., J, 3)``.
    """
    rest_offsets = rest_offsets.to(local_rotations.dtype)
    world_rot: list[torch.Tensor | None] = [None] * skeleton.num_joints
    world_pos: list[torch.Tensor | None] = [None] * skeleton.num_joints
    world_rot[0] = local_rotations[..., 0, :, :]
    world_pos[0] = root_translation
    for j in skeleton.topological_order[1:]:
        p = skeleton.parents[j]
        world_rot[j] = world_rot[p] @ local_rotations[..., j, :, :]
        world_pos[j] = world_pos[p] + (world_rot[p] @ rest_offsets[j][:, None])[..., 0]
    return torch.stack(world_pos, dim=-2)


# --- resampling --------------------------------------------------------------------------


def resample_positions(joints: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Linear interpolation along the frame axis (-3) of ``(..., frames, J, 3)``.

    Output frame k samples time ``k / dst_fps``; frames run while that time lies within the
    clip, ``(frames - 1) / src_fps``.
    """
    if not (math.isfinite(dst_fps) and dst_fps > 0):
        raise ValueError(f"fps must be a positive number, got {dst_fps!r}")
    frames = joints.shape[-3]
    if frames == 0 or abs(src_fps - dst_fps) <= 1e-9 * dst_fps:
        return joints
    count = int(math.floor((frames - 1) * dst_fps / src_fps + 1e-9)) + 1
    src = np.arange(count) * (src_fps / dst_fps)
    i0 = np.clip(np.floor(src).astype(np.int64), 0, frames - 1)
    i1 = np.minimum(i0 + 1, frames - 1)
    w = (src - i0)[:, None, None]
    a = np.take(joints, i0, axis=-3)
    b = np.take(joints, i1, axis=-3)
    return a + (b - a) * w


def resample_rotations(
    axis_angle: np.ndarray, translation: np.ndarray, src_fps: float, dst_fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Joint rotations by slerp and a translation linearly onto the time grid ``k / dst_fps``.

    Output frame k samples time ``k / dst_fps`` while it lies within the clip; rotations are
    interpolated between the two neighbouring source frames (the shorter arc), and output
    frames that fall on a source frame keep it bit for bit (for an integer rate ratio, e.g.
    120 → 30, every output frame does).

    Args:
        axis_angle: ``(frames, J, 3)``; translation: ``(frames, 3)``.
    Returns:
        ``(axis_angle (count, J, 3), translation (count, 3))``, new arrays.
    """
    frames = axis_angle.shape[0]
    if abs(src_fps - dst_fps) <= 1e-9 * dst_fps or frames <= 1:
        return axis_angle.copy(), translation.copy()
    count = int(math.floor((frames - 1) * dst_fps / src_fps + 1e-9)) + 1
    src = np.arange(count) * (src_fps / dst_fps)
    i0 = np.clip(np.floor(src + 1e-9).astype(np.int64), 0, frames - 1)
    i1 = np.minimum(i0 + 1, frames - 1)
    w = np.clip(src - i0, 0.0, 1.0)
    w = np.where(w < 1e-9, 0.0, w)
    q = axis_angle_to_quaternion_np(axis_angle)
    qi = slerp(q[i0], q[i1], np.repeat(w[:, None], axis_angle.shape[1], axis=1))
    out = quaternion_to_axis_angle_np(qi)
    exact = w == 0.0  # keep exact source frames bit for bit
    out[exact] = axis_angle[i0[exact]]
    trans = translation[i0] + (translation[i1] - translation[i0]) * w[:, None]
    return out, trans
