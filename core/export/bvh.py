"""`Motion` → BVH: one file per person, all persons in one shared world frame.

Joint positions are turned into a rest skeleton plus per-frame joint rotations:

* Rig (``rig``): ``"exact"`` (default) gives every child bone of a joint with several
  children its own helper joint, ``<Parent>_to_<Child>`` (``SpineShoulder_to_Neck``): a plain
  ``JOINT`` with a zero ``OFFSET`` and three rotation channels, placed between the parent and
  that child. A joint with one rotation cannot follow sibling bones whose angles to each
  other change from frame to frame (generated motion does that; captured rigs do not), a
  helper per bone can, so every bone direction is reproduced exactly. ``"plain"`` writes the
  skeleton's joints only; its error is what `export_error` reports. The project's reader
  (`core.data.bvh`) drops the helper joints again; other BVH importers read them as the
  ordinary joints they are.
* Rest skeleton: each bone's length is its mean length over the clip (per person); its
  offset direction is the bone's direction in the first frame where it has a length
  (normally frame 0). The rest pose is therefore the first frame's pose with mean bone
  lengths, and frame 0's rotations are close to the identity. The root ``OFFSET`` is zero;
  its world position goes into the root's position channels every frame. Bone lengths that
  change over the clip (tracked, not skeleton-derived, joints) cannot be reproduced by
  rotations; that part of the error remains with either rig.
* Rotations, joint by joint from the root outwards (each in its parent's frame):
  - a joint whose child bones span a plane or more in the rest pose (a pelvis with two
    hips and a spine, a chest with a neck and two shoulders) gets the rotation that best
    takes all its rest child offsets to its current child bones, a least-squares (Kabsch)
    fit (through its helper joints with the exact rig); exact only where the bones move
    rigidly together, so the exact rig's helpers carry the rest;
  - a joint with one child bone (or collinear ones), and every helper joint, gets the
    swing, the smallest rotation taking the rest bone direction to the current one in the
    parent's frame: zero twist relative to its parent, which varies continuously with the
    bone direction (the one singular case is a bone pointing exactly opposite to its rest
    direction relative to its parent; there a half turn about a fixed perpendicular axis is
    used);
  - a leaf joint keeps its parent's orientation (identity local rotation).
* Euler angles: ``rotation_order`` (``"ZXY"`` by default, any permutation of XYZ) for every
  joint; ``CHANNELS 6 Xposition Yposition Zposition <rotations>`` on the root and
  ``CHANNELS 3 <rotations>`` elsewhere; ``R = R_first @ R_second @ R_third`` as BVH readers
  compose them (see `core.geometry`). Angles are unwrapped along time so channels do not
  jump by 360°.
* Leaves end with an ``End Site`` a quarter of their bone's length beyond them (Blender's
  importer needs a non-zero bone tail).
* Units: ``unit_scale`` metres per file unit (1.0: metres; 0.01: centimetres).
* Names: whitespace in joint names becomes ``_`` (BVH names are single words).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.atomic import atomic_path
from core.geometry import kabsch_rotation, matrix_to_euler, swing_rotation
from core.motion import Motion
from core.skeleton import Skeleton

ROTATION_ORDERS = ("ZXY", "XYZ", "XZY", "YXZ", "YZX", "ZYX")
RIGS = ("exact", "plain")
_EPS = 1e-9
_END_SITE_FRACTION = 0.25


def helper_joint_name(parent: str, child: str) -> str:
    """The name of the exact rig's helper joint between ``parent`` and ``child``."""
    return f"{parent}_to_{child}"


@dataclass(frozen=True)
class ExportRig:
    """The joints one BVH file holds.

    Attributes:
        skeleton: the written hierarchy (BVH names); the first joints are the motion
            skeleton's, in its order, then the helper joints.
        source: per written joint, the motion joint whose position it has (a helper sits
            on its parent).
        helpers: how many helper joints there are (the last ones).
    """

    skeleton: Skeleton
    source: tuple[int, ...]
    helpers: int


def export_rig(skeleton: Skeleton, rig: str = "exact") -> ExportRig:
    """The written joints of ``skeleton`` for ``rig`` (``"exact"`` or ``"plain"``)."""
    if rig not in RIGS:
        raise ValueError(f"rig must be one of {', '.join(RIGS)}, got {rig!r}")
    names = _bvh_names(skeleton)
    parents = list(skeleton.parents)
    source = list(range(skeleton.num_joints))
    if rig == "exact":
        children: list[list[int]] = [[] for _ in names]
        for j, p in enumerate(skeleton.parents):
            if p >= 0:
                children[p].append(j)
        taken = set(names)
        for j, kids in enumerate(children):
            if len(kids) < 2:
                continue
            for c in kids:
                name = base = helper_joint_name(names[j], names[c])
                k = 1
                while name in taken:
                    k += 1
                    name = f"{base}_{k}"
                taken.add(name)
                names.append(name)
                parents.append(j)
                source.append(j)
                parents[c] = len(names) - 1
    out = Skeleton(skeleton.name, tuple(names), tuple(parents))
    return ExportRig(out, tuple(source), len(names) - skeleton.num_joints)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and a mask of the (near-)zero ones."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    small = n[..., 0] < _EPS
    return v / np.where(small[..., None], 1.0, n), small


def solve_rotations(joints: np.ndarray, skeleton: Skeleton, helpers: int = 0):
    """Rest offsets and local rotations that reproduce one person's joint positions.

    Args:
        joints: ``(T, J, 3)`` positions.
        helpers: the last ``helpers`` joints are helper joints (`export_rig`): a joint
            whose children are helpers fits its rotation to the helpers' children.
    Returns:
        ``(offsets (J, 3), local_rotations (T, J, 3, 3), root_positions (T, 3))``; offsets
        are relative to each joint's parent (the root's is zero), in the units of
        ``joints``.
    """
    x = np.asarray(joints, dtype=np.float64)
    frames, count = x.shape[0], skeleton.num_joints
    parents = skeleton.parents
    children: list[list[int]] = [[] for _ in range(count)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    is_helper = [j >= count - helpers for j in range(count)]
    bones = np.zeros_like(x)
    for j, p in enumerate(parents):
        if p >= 0:
            bones[:, j] = x[:, j] - x[:, p]
    lengths = np.linalg.norm(bones, axis=-1)  # (T, J)
    mean_len = lengths.mean(axis=0) if frames else np.zeros(count)
    offsets = np.zeros((count, 3))
    for j in range(1, count):
        nonzero = np.flatnonzero(lengths[:, j] > _EPS)
        if mean_len[j] > _EPS and nonzero.size and not is_helper[j]:
            f = nonzero[0]
            offsets[j] = bones[f, j] / lengths[f, j] * mean_len[j]
    eye = np.broadcast_to(np.eye(3), (frames, 3, 3))
    world: list[np.ndarray | None] = [None] * count
    local = np.empty((frames, count, 3, 3))
    for j in skeleton.topological_order:
        parent_world = eye if parents[j] < 0 else world[parents[j]]
        # A helper sits on its parent: its child's bone starts at the parent too.
        fit = [children[c][0] if is_helper[c] and children[c] else c for c in children[j]]
        kids = [c for c in fit if mean_len[c] > _EPS]
        if not kids:
            rot = eye
        else:
            rest = offsets[kids]  # (C, 3)
            current = np.einsum("tji,tcj->tci", parent_world, bones[:, kids])  # parent frame
            sv = np.linalg.svd(rest, compute_uv=False)
            if len(kids) >= 2 and sv[1] > 0.05 * sv[0]:
                rot = kabsch_rotation(rest, current)
            else:
                aim = int(np.argmax(mean_len[kids]))
                a, _ = _unit(rest[aim])
                u, small = _unit(current[:, aim])
                u[small] = a
                rot = swing_rotation(a, u)
        local[:, j] = rot
        world[j] = parent_world @ rot
    return offsets, local, x[:, 0].copy()


def _dfs_order(skeleton: Skeleton) -> list[tuple[int, int]]:
    """``(joint, depth)`` in depth-first order, children by index."""
    children: list[list[int]] = [[] for _ in range(skeleton.num_joints)]
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            children[p].append(j)
    out, stack = [], [(0, 0)]
    while stack:
        j, d = stack.pop()
        out.append((j, d))
        stack.extend((c, d + 1) for c in reversed(children[j]))
    return out


def _bvh_names(skeleton: Skeleton) -> list[str]:
    names, seen = [], set()
    for i, n in enumerate(skeleton.joint_names):
        name = re.sub(r"\s+", "_", n.strip()) or f"joint{i}"
        base, k = name, 1
        while name in seen:
            k += 1
            name = f"{base}_{k}"
        seen.add(name)
        names.append(name)
    return names


def _fmt(v: float) -> str:
    s = f"{v:.6f}"
    return "0.000000" if s == "-0.000000" else s


def _check_options(rotation_order: str, fps: float, unit_scale: float, rig: str) -> str:
    order = rotation_order.upper()
    if order not in ROTATION_ORDERS:
        raise ValueError(
            f"rotation order must be one of {', '.join(ROTATION_ORDERS)}, got {rotation_order!r}"
        )
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not (math.isfinite(unit_scale) and unit_scale > 0):
        raise ValueError(f"unit_scale must be a positive number, got {unit_scale!r}")
    if rig not in RIGS:
        raise ValueError(f"rig must be one of {', '.join(RIGS)}, got {rig!r}")
    return order


def bvh_text(
    joints: np.ndarray,
    skeleton: Skeleton,
    fps: float,
    rotation_order: str = "ZXY",
    unit_scale: float = 1.0,
    rig: str = "exact",
) -> str:
    """One person's ``(T, J, 3)`` positions (metres) → BVH text (see the module notes)."""
    order = _check_options(rotation_order, fps, unit_scale, rig)
    x = np.asarray(joints, dtype=np.float64) / unit_scale
    if x.ndim != 3 or x.shape[1:] != (skeleton.num_joints, 3) or x.shape[0] == 0:
        raise ValueError(
            f"expected joints of shape (frames ≥ 1, {skeleton.num_joints}, 3), got {x.shape}"
        )
    if not np.isfinite(x).all():
        raise ValueError("joint positions contain NaN or infinite values")
    written = export_rig(skeleton, rig)
    skeleton = written.skeleton
    x = x[:, list(written.source)]
    offsets, local, root = solve_rotations(x, skeleton, written.helpers)
    angles = matrix_to_euler(local, order)  # (T, J, 3) degrees
    angles = np.degrees(np.unwrap(np.radians(angles), axis=0))
    names = skeleton.joint_names
    rot_channels = " ".join(f"{a}rotation" for a in order)
    has_children = [False] * skeleton.num_joints
    for p in skeleton.parents:
        if p >= 0:
            has_children[p] = True

    lines = ["HIERARCHY"]
    dfs = _dfs_order(skeleton)
    open_depths: list[int] = []
    for j, depth in dfs:
        while open_depths and open_depths[-1] >= depth:
            d = open_depths.pop()
            lines.append("\t" * d + "}")
        ind = "\t" * depth
        if j == 0:
            lines += [f"ROOT {names[j]}", "{", "\tOFFSET 0.000000 0.000000 0.000000",
                      f"\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}"]  # fmt: skip
        else:
            o = offsets[j]
            lines += [f"{ind}JOINT {names[j]}", f"{ind}{{",
                      f"{ind}\tOFFSET {_fmt(o[0])} {_fmt(o[1])} {_fmt(o[2])}",
                      f"{ind}\tCHANNELS 3 {rot_channels}"]  # fmt: skip
        if not has_children[j]:
            end = _end_site_offset(offsets[j], x)
            lines += [f"{ind}\tEnd Site", f"{ind}\t{{",
                      f"{ind}\t\tOFFSET {_fmt(end[0])} {_fmt(end[1])} {_fmt(end[2])}",
                      f"{ind}\t}}"]  # fmt: skip
        open_depths.append(depth)
    while open_depths:
        lines.append("\t" * open_depths.pop() + "}")
    frames = x.shape[0]
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.8f}"]
    columns = [root] + [angles[:, j] for j, _ in dfs]
    table = np.concatenate(columns, axis=1)
    table[np.abs(table) < 5e-7] = 0.0  # no "-0.000000"
    buf = io.StringIO()
    np.savetxt(buf, table, fmt="%.6f", delimiter=" ")
    return "\n".join(lines) + "\n" + buf.getvalue()


def _end_site_offset(offset: np.ndarray, x: np.ndarray) -> np.ndarray:
    length = float(np.linalg.norm(offset))
    if length > _EPS:
        return offset * _END_SITE_FRACTION
    extent = float(np.ptp(x[0], axis=0).max()) if x.size else 0.0
    return np.array([0.0, max(extent, 1.0) * 0.01, 0.0])


def bvh_paths(path: str | os.PathLike, persons: int) -> list[Path]:
    """The files `save_bvh` writes: ``path`` itself for one person, else ``stem_p0.bvh`` ..."""
    path = Path(path)
    if persons == 1:
        return [path]
    return [path.with_name(f"{path.stem}_p{i}{path.suffix}") for i in range(persons)]


def bvh_texts(
    motion: Motion, rotation_order: str = "ZXY", unit_scale: float = 1.0, rig: str = "exact"
) -> list[str]:
    """One BVH text per person of ``motion`` (`bvh_text`)."""
    return [
        bvh_text(motion.joints[p], motion.skeleton, motion.fps, rotation_order, unit_scale, rig)
        for p in range(motion.num_persons)
    ]


def save_bvh(
    motion: Motion,
    path: str | os.PathLike,
    rotation_order: str = "ZXY",
    unit_scale: float = 1.0,
    rig: str = "exact",
    texts: list[str] | None = None,
) -> list[Path]:
    """Write ``motion`` as BVH, one file per person (see `bvh_paths`), atomically.

    All files are written before any is put in place; on an error none is.

    Args:
        texts: the files' text when already made by `bvh_texts` (with these options).
    Returns:
        the paths written.
    """
    path = Path(path)
    if path.suffix.lower() != ".bvh":
        raise ValueError(f"{path}: a BVH file name must end in .bvh")
    if texts is None:
        texts = bvh_texts(motion, rotation_order, unit_scale, rig)
    if len(texts) != motion.num_persons:
        raise ValueError(f"{path}: expected {motion.num_persons} BVH texts, got {len(texts)}")
    targets = bvh_paths(path, motion.num_persons)
    with contextlib.ExitStack() as stack:
        for target, text in zip(targets, texts, strict=True):
            tmp = stack.enter_context(atomic_path(target))
            tmp.write_text(text, encoding="utf-8")
    return targets


@dataclass(frozen=True)
class PositionError:
    """How far the joint positions a BVH reader computes are from the motion's (metres)."""

    max_m: float
    mean_m: float

    def __str__(self) -> str:
        return f"max {self.max_m * 1000:.3f} mm, mean {self.mean_m * 1000:.3f} mm"


def export_error(
    motion: Motion,
    rotation_order: str = "ZXY",
    unit_scale: float = 1.0,
    rig: str = "exact",
    texts: list[str] | None = None,
) -> PositionError:
    """Read the BVH text of ``motion`` back (the project's parser and forward kinematics,
    helper joints skipped) and measure the joint position error over persons and frames.

    Args:
        texts: the text `bvh_texts` made with these options (made here when ``None``).
    """
    from core.data.bvh import bvh_positions, parse_bvh_text

    if texts is None:
        texts = bvh_texts(motion, rotation_order, unit_scale, rig)
    wanted = _bvh_names(motion.skeleton)
    worst, total, count = 0.0, 0.0, 0
    for p, text in enumerate(texts):
        bvh = parse_bvh_text(text, source=f"person {p}")
        node = {name: i for i, name in enumerate(bvh.names)}
        back = bvh_positions(bvh, [node[n] for n in wanted]) * unit_scale
        dist = np.linalg.norm(back - motion.joints[p].astype(np.float64), axis=-1)
        worst = max(worst, float(dist.max()))
        total, count = total + float(dist.sum()), count + dist.size
    return PositionError(worst, total / max(count, 1))
