"""BVH motion-capture files → `Motion`.

Reading happens in two steps:

* `read_bvh` / `parse_bvh_text` parse a file into a `BVHData` (hierarchy, channels, frame
  time and the raw ``(frames, channels)`` motion array). Any error raises `BVHError`, whose
  message names the file, the line and what was expected there.
* `bvh_positions` runs forward kinematics: joint positions in file units.

The package: `parser` (text → `BVHData`), `kinematics` (positions, units, up axis),
`loading` (files → `Motion`, resampling), `labels` (label policies) and `source` (the
``bvh`` data source of ``prepare``). Rotation maths lives in `core.geometry`.

`load_bvh` (one file, one person) and `load_bvh_take` (several files of one take that share
one world frame, one person per file) turn those into a `Motion` in metres, Y up, with
optional resampling. `load_bvh_folder` imports a folder of labelled clips and skips bad
files with their reason.

Conventions and policies
------------------------
* Hierarchy: exactly one ``ROOT``. A file with several ``ROOT`` blocks raises `BVHError`
  (a `Motion` skeleton has one root; split such files per root first).
* Channels: any subset and order of ``X/Y/Zposition`` and ``X/Y/Zrotation`` per joint
  (names are case-insensitive, duplicates are an error). Position channels, on any joint,
  replace the matching component of the joint's ``OFFSET``; the other components keep the
  offset. Rotation channels compose in the listed order as intrinsic rotations:
  ``CHANNELS 3 Zrotation Xrotation Yrotation`` gives ``R = Rz(z) @ Rx(x) @ Ry(y)``, angles in
  degrees. A joint's position is ``parent_pos + parent_world_R @ translation`` and its
  world rotation ``parent_world_R @ R``.
* Motion data: one frame per line with exactly one value per channel. Frames wrapped over
  several lines are accepted when the total number of values is right. Fewer values than
  ``Frames:`` promises (a truncated file), extra data, non-numbers or non-finite values
  raise `BVHError` with the line number.
* End Sites are parsed as extra nodes named ``<parent>_End``; `load_bvh` drops them unless
  ``keep_end_sites=True``.
* Helper joints of the project's exact export (`core.export.bvh`): a joint named
  ``<parent>_to_<child>`` with a zero offset, no position channels and that one child joint
  is dropped (its child hangs from the parent), so the project's own files load back on the
  motion's skeleton.
* Static root: with ``drop_static_root=True`` (default), where the root leads through a
  chain of single-child nodes to a joint with several child joints (a pelvis), the top of
  that chain whose rotation channels never change over a clip of two or more frames is
  removed; the first remaining node becomes joint 0. Such a root is a trajectory or
  reference node, not a body joint: its translation, if any, is already in its
  descendants' world positions. A skeleton without such a branching joint is never cut. This drops Bandai-Namco's ``joint_Root`` (at the origin
  in most clips, but carrying part of the trajectory along Z in four short ds1 clips).
  Joint positions are computed before the drop, so they are unchanged.
* Units (metres per file unit): ``unit_scale`` if given; otherwise inferred from the
  figure's height, the largest extent along the up axis of all joints and end sites over
  all frames (file units). Of the candidates metres (1), centimetres (0.01), millimetres
  (0.001), inches (0.0254) and CMU units (0.056444), the one that brings that height
  closest to 1.65 m (a standing adult, head end to toes) on a log scale wins. That rule
  assumes a human that stands up at some point in the clip; pass ``unit_scale`` for other
  rigs or clips.
* Up axis: ``up_axis="y"`` (default, BVH's usual convention) or ``"z"`` (converted to Y up
  by ``(x, y, z) → (x, z, -y)``).
* Resampling to ``fps``: linear interpolation of joint positions at times ``k / fps`` that
  lie within the clip (the last frame is kept only where it falls on that grid).
* Joint order: depth-first file order (the root first). If the joint names and parent
  relations are those of a built-in skeleton (NTU-25, SMPL-24), the joints are reordered
  to it and the built-in `Skeleton` is used, so exported built-in clips load back as such.
"""

from __future__ import annotations

from core.data.bvh import source as _source  # noqa: F401  registers the "bvh" data source
from core.data.bvh.kinematics import (
    TYPICAL_HEIGHT_M,
    UNIT_CANDIDATES,
    bvh_positions,
    figure_height,
    infer_unit_scale,
)
from core.data.bvh.labels import (
    BANDAI_PATTERN,
    CMU_INDEX_NAME,
    CSVLabels,
    Labeler,
    label_from_filename,
    label_from_sidecar,
    labels_from_csv,
)
from core.data.bvh.loading import load_bvh, load_bvh_folder, load_bvh_take, resample_motion
from core.data.bvh.parser import CHANNEL_NAMES, BVHData, BVHError, parse_bvh_text, read_bvh

__all__ = [
    "BANDAI_PATTERN",
    "CHANNEL_NAMES",
    "CMU_INDEX_NAME",
    "TYPICAL_HEIGHT_M",
    "UNIT_CANDIDATES",
    "BVHData",
    "BVHError",
    "CSVLabels",
    "Labeler",
    "bvh_positions",
    "figure_height",
    "infer_unit_scale",
    "label_from_filename",
    "label_from_sidecar",
    "labels_from_csv",
    "load_bvh",
    "load_bvh_folder",
    "load_bvh_take",
    "parse_bvh_text",
    "read_bvh",
    "resample_motion",
]
