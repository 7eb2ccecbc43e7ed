"""Rotation conversions: matrix ↔ 6D ↔ axis-angle (torch, any leading batch shape).

6D is the first two columns of the rotation matrix, ``(..., 6) = [R[:, 0], R[:, 1]]``; it is
mapped back by Gram–Schmidt.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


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
