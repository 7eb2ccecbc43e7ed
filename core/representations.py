"""Model representations of motion and their inverses.

Two representations, both as ``(persons, frames, vertices, channels)`` tensors:

* limb vectors (NTU, GTA, BVH rigs): vertex 0 holds the root position relative to the mean
  root over all frames and persons; vertex ``j ≥ 1`` holds the unit vector from joint j's
  parent to joint j. Bone lengths and the removed mean are kept aside to invert it.
* 6D rotations + translation (SMPL data): vertices ``0..J-1`` hold local joint rotations in
  6D, vertex ``J`` holds the root translation in its first three channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from core.geometry import forward_kinematics, rot6d_to_matrix
from core.skeleton import Skeleton

__all__ = [
    "LIMB_EPS",
    "LimbRepresentation",
    "bone_lengths",
    "joints_to_limbs",
    "limbs_to_joints",
    "rest_offsets_from_joints",
    "rot6d_translation_to_joints",
]

LIMB_EPS = 1e-4


def _tensor(x) -> torch.Tensor:
    return x if isinstance(x, torch.Tensor) else torch.as_tensor(x)


def bone_lengths(joints, skeleton: Skeleton) -> torch.Tensor:
    """Mean length of each joint's bone over frames.

    Args:
        joints: ``(persons, frames, J, 3)``.
    Returns:
        ``(persons, J)``; entry 0 (the root, no bone) is zero.
    """
    joints = _tensor(joints)
    parents = torch.tensor([max(p, 0) for p in skeleton.parents])
    lengths = (joints - joints[..., parents, :]).norm(dim=-1).mean(dim=-2)
    return lengths


@dataclass
class LimbRepresentation:
    """Limb-vector representation of one clip.

    Attributes:
        tensor: ``(persons, frames, J, 3)``: centred root at vertex 0, unit limbs elsewhere.
        bone_lengths: ``(persons, J)`` metres.
        origin: ``(3,)`` mean root position that was removed.
    """

    tensor: torch.Tensor
    bone_lengths: torch.Tensor
    origin: torch.Tensor


def joints_to_limbs(joints, skeleton: Skeleton) -> LimbRepresentation:
    """``(persons, frames, J, 3)`` joint positions → `LimbRepresentation`."""
    joints = _tensor(joints)
    parents = torch.tensor([max(p, 0) for p in skeleton.parents])
    vectors = joints - joints[..., parents, :]
    units = vectors / (vectors.norm(dim=-1, keepdim=True) + LIMB_EPS)
    origin = joints[..., 0, :].reshape(-1, 3).mean(0)
    root = joints[..., 0, :] - origin
    tensor = torch.cat([root[..., None, :], units[..., 1:, :]], dim=-2)
    return LimbRepresentation(tensor, bone_lengths(joints, skeleton), origin)


def limbs_to_joints(tensor, lengths, skeleton: Skeleton, origin=None) -> torch.Tensor:
    """Invert `joints_to_limbs`: walk the hierarchy from the root adding scaled unit limbs.

    Args:
        tensor: ``(..., frames, J, 3)``; limb vertices are renormalised, so raw network
            output of any length works.
        lengths: bone lengths broadcastable to ``(..., J)`` (per person or shared).
        origin: optional ``(3,)`` added back to every position.
    Returns:
        ``(..., frames, J, 3)`` joint positions.
    """
    tensor = _tensor(tensor)
    lengths = _tensor(lengths).to(tensor.dtype)
    units = tensor / tensor.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    limbs = units * lengths[..., None, :, None]
    positions: list[torch.Tensor | None] = [None] * skeleton.num_joints
    positions[0] = tensor[..., 0, :]
    for j in skeleton.topological_order[1:]:
        positions[j] = positions[skeleton.parents[j]] + limbs[..., j, :]
    joints = torch.stack(positions, dim=-2)
    if origin is not None:
        joints = joints + _tensor(origin).to(joints.dtype)
    return joints


def rest_offsets_from_joints(rest_joints, skeleton: Skeleton) -> torch.Tensor:
    """``(J, 3)`` rest pose → ``(J, 3)`` offsets from each parent (root offset zero)."""
    rest_joints = _tensor(rest_joints)
    parents = torch.tensor([max(p, 0) for p in skeleton.parents])
    return rest_joints - rest_joints[parents]


def rot6d_translation_to_joints(
    tensor: torch.Tensor, rest_offsets: torch.Tensor, skeleton: Skeleton
) -> torch.Tensor:
    """6D + translation representation ``(..., J + 1, 6)`` → joints ``(..., J, 3)``."""
    rotations = rot6d_to_matrix(tensor[..., : skeleton.num_joints, :])
    translation = tensor[..., skeleton.num_joints, :3]
    return forward_kinematics(rotations, rest_offsets, translation, skeleton)
