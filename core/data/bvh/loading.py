"""BVH files → `Motion`: `load_bvh` (one file), `load_bvh_take` (the files of one take, one
person each), `load_bvh_folder` (a labelled folder, skipping bad files with their reason)
and `resample_motion`."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.data.bvh.kinematics import bvh_positions, figure_height, infer_unit_scale, to_y_up
from core.data.bvh.labels import make_labeler
from core.data.bvh.parser import MAX_NODE_FRAMES, BVHData, BVHError, read_bvh
from core.geometry import resample_positions
from core.motion import Motion
from core.skeleton import BUILTIN_SKELETONS, Skeleton


def resample_motion(motion: Motion, fps: float) -> Motion:
    """A copy of ``motion`` at ``fps`` (linear interpolation of joint positions)."""
    joints = resample_positions(motion.joints.astype(np.float64), motion.fps, fps)
    return Motion(
        joints=joints,
        skeleton=motion.skeleton,
        fps=float(fps),
        action=motion.action,
        seed=motion.seed,
        metadata={**motion.metadata, "resampled_from_fps": motion.fps},
    )


def _kept_nodes(bvh: BVHData, keep_end_sites: bool, drop_static_root: bool) -> list[int]:
    """Node indices that become joints, root first (after dropping static roots)."""
    root = 0
    dropped: set[int] = set()
    if drop_static_root and bvh.num_frames >= 2:
        children: list[list[int]] = [[] for _ in bvh.names]
        for j, p in enumerate(bvh.parents):
            if p >= 0:
                children[p].append(j)
        chain, node = [], 0
        while True:  # the single-child chain down to the first joint with several children
            kids = children[node]
            joints = [c for c in kids if not bvh.is_end_site[c]]
            if len(joints) != 1 or len(kids) != 1:
                break
            chain.append(node)
            node = joints[0]
        if len(joints) >= 2:
            for j in chain:  # drop the non-rotating top of that chain
                rot = [k for k, c in enumerate(bvh.channels[j]) if c.endswith("rotation")]
                values = bvh.node_motion(j)[:, rot]
                if values.size and not np.all(values == values[:1]):
                    break
                dropped.add(j)
                root = children[j][0]
    under = [False] * len(bvh.names)  # depth-first order: a parent precedes its children
    for j, p in enumerate(bvh.parents):
        under[j] = j == root or (p >= 0 and under[p])
    return [
        j for j in range(len(bvh.names)) if under[j] and (keep_end_sites or not bvh.is_end_site[j])
    ]


def _export_helper_nodes(bvh: BVHData) -> set[int]:
    """The helper joints of the project's exact BVH export (`core.export.bvh`): a joint
    named ``<parent>_to_<child>`` with a zero offset, no position channels and that one
    child joint. It sits on its parent; dropping it loses no position."""
    children: list[list[int]] = [[] for _ in bvh.names]
    for j, p in enumerate(bvh.parents):
        if p >= 0:
            children[p].append(j)
    helpers = set()
    for j, p in enumerate(bvh.parents):
        kids = children[j]
        if (
            p >= 0
            and len(kids) == 1
            and not bvh.is_end_site[kids[0]]
            and bvh.names[j] == f"{bvh.names[p]}_to_{bvh.names[kids[0]]}"
            and not np.any(bvh.offsets[j])
            and not any(c.endswith("position") for c in bvh.channels[j])
        ):
            helpers.add(j)
    return helpers


def _skeleton_for(name: str, bvh: BVHData, kept: list[int]) -> tuple[Skeleton, list[int]]:
    """The skeleton of the kept nodes, and the node index for each of its joints (a joint's
    parent is its nearest kept ancestor)."""
    names = [bvh.names[j] for j in kept]
    kept_set = set(kept)

    def kept_parent(j: int) -> int:
        p = bvh.parents[j]
        while p not in kept_set:
            p = bvh.parents[p]
        return p

    parent_names = [None if i == 0 else bvh.names[kept_parent(j)] for i, j in enumerate(kept)]
    pairs = dict(zip(names, parent_names, strict=True))
    for builtin in BUILTIN_SKELETONS.values():
        if set(builtin.joint_names) != set(names):
            continue
        ok = all(
            pairs[n] == (None if p < 0 else builtin.joint_names[p])
            for n, p in zip(builtin.joint_names, builtin.parents, strict=True)
        )
        if ok:
            node_of = {bvh.names[j]: j for j in kept}
            return builtin, [node_of[n] for n in builtin.joint_names]
    try:
        skeleton = Skeleton.from_hierarchy(name, list(zip(names, parent_names, strict=True)))
    except ValueError as exc:
        raise BVHError(f"{bvh.source}: {exc}") from None
    return skeleton, kept


@dataclass
class _Loaded:
    skeleton: Skeleton
    positions: np.ndarray  # (T, J, 3) file units, Y up
    height: float  # file units
    fps: float
    dropped: list[str]


def _load_one(path, up_axis: str, keep_end_sites: bool, drop_static_root: bool) -> _Loaded:
    bvh = read_bvh(path)
    if bvh.num_frames == 0:
        raise BVHError(f"{bvh.source}: expected at least one frame of motion, found 'Frames: 0'")
    helpers = _export_helper_nodes(bvh)
    kept = [j for j in _kept_nodes(bvh, keep_end_sites, drop_static_root) if j not in helpers]
    skeleton, nodes = _skeleton_for(Path(path).stem, bvh, kept)
    everything = to_y_up(bvh_positions(bvh), up_axis)
    if not np.isfinite(everything).all():
        raise BVHError(f"{bvh.source}: joint positions overflow (offsets or channel values too "
                       "large)")  # fmt: skip
    height = figure_height(everything[:, _kept_nodes(bvh, True, drop_static_root)])
    positions = everything[:, nodes]
    kept_set = set(kept) | helpers
    roots = [j for j in range(len(bvh.names)) if j not in kept_set and not bvh.is_end_site[j]]
    return _Loaded(skeleton, positions, height, bvh.fps, [bvh.names[j] for j in roots])


def load_bvh(
    path: str | os.PathLike,
    fps: float | None = None,
    unit_scale: float | None = None,
    *,
    up_axis: str = "y",
    keep_end_sites: bool = False,
    drop_static_root: bool = True,
    action: str | None = None,
) -> Motion:
    """One BVH file → a one-person `Motion` (metres, Y up).

    Args:
        fps: resample to this frame rate (default: the file's, ``1 / Frame Time``).
        unit_scale: metres per file unit; inferred from the figure's height when ``None``.
        up_axis: the file's up axis, ``"y"`` or ``"z"``.
        keep_end_sites: keep End Sites as joints (``<parent>_End``).
        drop_static_root: drop a non-rotating single-child root (see the module notes).
        action: label stored on the motion.
    Raises:
        BVHError: unreadable or malformed file, no frames, units that cannot be inferred.
    """
    return load_bvh_take(
        [path],
        fps=fps,
        unit_scale=unit_scale,
        up_axis=up_axis,
        keep_end_sites=keep_end_sites,
        drop_static_root=drop_static_root,
        action=action,
    )


def load_bvh_take(
    paths: Sequence[str | os.PathLike],
    fps: float | None = None,
    unit_scale: float | None = None,
    *,
    up_axis: str = "y",
    keep_end_sites: bool = False,
    drop_static_root: bool = True,
    action: str | None = None,
) -> Motion:
    """Several BVH files of one take (one performer each, one shared world frame) → a
    multi-person `Motion`, persons in the order of ``paths``.

    All files must have the same joint names and hierarchy (bone lengths may differ) and
    the same frame rate unless ``fps`` resamples them; longer files are cut to the shortest.
    Inferred units use the mean figure height over the files, so all share one scale.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise BVHError("load_bvh_take: expected at least one BVH file, got none")
    if unit_scale is not None and not (math.isfinite(unit_scale) and unit_scale > 0):
        raise BVHError(f"unit_scale must be a positive number (metres per unit), got {unit_scale}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise BVHError(f"fps must be a positive number, got {fps}")
    loaded = [_load_one(p, up_axis, keep_end_sites, drop_static_root) for p in paths]
    first = loaded[0]
    for path, other in zip(paths[1:], loaded[1:], strict=True):
        a, b = first.skeleton, other.skeleton
        if a.joint_names != b.joint_names or a.parents != b.parents:
            diff = _first_difference(a, b)
            raise BVHError(
                f"{path}: expected the same skeleton as {paths[0]} (one take), but {diff}"
            )
        if fps is None and abs(other.fps - first.fps) > 1e-6 * first.fps:
            raise BVHError(
                f"{path}: expected the frame rate of {paths[0]} ({first.fps:g} fps), found "
                f"{other.fps:g} fps; pass fps to resample both"
            )
    inferred = unit_scale is None
    if inferred:
        heights = [x.height for x in loaded]
        unit_scale = infer_unit_scale(float(np.mean(heights)), str(paths[0]))
    target_fps = first.fps if fps is None else float(fps)
    for path, x in zip(paths, loaded, strict=True):  # resampled size, before allocating it
        frames = math.floor((x.positions.shape[0] - 1) * target_fps / x.fps) + 1
        if frames * x.positions.shape[1] > MAX_NODE_FRAMES:
            raise BVHError(f"{path}: resampled to {target_fps:g} fps it would hold {frames} "
                           f"frames of {x.positions.shape[1]} joints, more than "
                           f"{MAX_NODE_FRAMES} in all")  # fmt: skip
    persons = [resample_positions(x.positions, x.fps, target_fps) for x in loaded]
    frames = min(p.shape[0] for p in persons)
    with np.errstate(all="ignore"):
        joints = (np.stack([p[:frames] for p in persons]) * unit_scale).astype(np.float32)
    if not np.isfinite(joints).all():
        raise BVHError(f"{paths[0]}: joint positions do not fit float32 metres (values too "
                       "large for the unit scale)")  # fmt: skip
    skeleton = first.skeleton
    if len(paths) > 1 and skeleton.name == paths[0].stem:
        skeleton = Skeleton(
            "+".join(p.stem for p in paths),
            skeleton.joint_names,
            skeleton.parents,
            skeleton.left_joints,
            skeleton.right_joints,
        )
    metadata = {
        "source": str(paths[0]) if len(paths) == 1 else [str(p) for p in paths],
        "format": "bvh",
        "unit_scale": unit_scale,
        "unit_inferred": inferred,
        "source_fps": first.fps,
    }
    if first.dropped:
        metadata["dropped_static_joints"] = first.dropped
    if len(paths) > 1:
        metadata["source_frames"] = [p.shape[0] for p in persons]
    return Motion(joints, skeleton, fps=target_fps, action=action, metadata=metadata)


def _first_difference(a: Skeleton, b: Skeleton) -> str:
    if a.num_joints != b.num_joints:
        return f"it has {b.num_joints} joints instead of {a.num_joints}"
    for i in range(a.num_joints):
        if a.joint_names[i] != b.joint_names[i]:
            return f"joint {i} is {b.joint_names[i]!r} instead of {a.joint_names[i]!r}"
        if a.parents[i] != b.parents[i]:
            return f"joint {a.joint_names[i]!r} has another parent"
    return "the hierarchies differ"


def load_bvh_folder(
    folder: str | os.PathLike,
    labels="filename",
    *,
    fps: float | None = None,
    unit_scale: float | None = None,
    recursive: bool = False,
    **load_kwargs,
) -> tuple[list[Motion], list[int], tuple[str, ...], list[tuple[Path, str]]]:
    """Import every ``*.bvh`` in a folder (sorted by name), one person per file.

    Args:
        labels: ``"filename"`` (Bandai pattern), ``"sidecar"`` (JSON beside each file), a
            regex with a named group ``action`` matched against file names, a path to a
            ``.csv`` index (CMU), a callable ``path -> label or None``, or ``"none"``.
        fps, unit_scale, load_kwargs: passed to `load_bvh`.
    Returns:
        ``(motions, labels, class_names, skipped)``: labels index the sorted
        ``class_names`` (``-1`` everywhere with ``labels="none"``); ``skipped`` lists
        ``(path, reason)`` for files that failed to load or have no label.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: folder not found")
    labeler = make_labeler(labels)
    files = sorted(folder.rglob("*.bvh") if recursive else folder.glob("*.bvh"))
    loaded: list[tuple[Motion, str | None]] = []
    skipped: list[tuple[Path, str]] = []
    for path in files:
        try:
            label = labeler(path) if labeler is not None else None
        except (ValueError, OSError) as exc:
            skipped.append((path, f"label: {exc}"))
            continue
        if labeler is not None and not label:
            skipped.append((path, "no label found for this file"))
            continue
        try:
            motion = load_bvh(path, fps=fps, unit_scale=unit_scale, action=label, **load_kwargs)
        except (ValueError, OSError) as exc:
            skipped.append((path, str(exc)))
            continue
        loaded.append((motion, label))
    class_names = tuple(sorted({label for _, label in loaded if label}))
    index = {name: i for i, name in enumerate(class_names)}
    motions = [m for m, _ in loaded]
    label_ids = [index[label] if label else -1 for _, label in loaded]
    return motions, label_ids, class_names, skipped
