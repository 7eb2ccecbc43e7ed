"""GTA Combat (2–5 persons, 22 joints) → `Motion`.

The joint list is GTA-IM's 22-joint body (``head_top … left_ankle``, `GTA_RELEASE_ORDER`),
whose limbs coarsen 22 → 10 → 4 → 1 as the reference implementation reports for GTA. The
`GTA22` skeleton reorders it so that the pelvis-like ``spine4`` is joint 0 (a `Skeleton`'s
root must be joint 0); loaders map release order → `GTA22` order.

THE RELEASE LAYOUT IS ASSUMED, NOT KNOWN (see docs/datasets.md). Read here: one file per
sample, ``.npz`` (always) or ``.pkl`` (only with ``trust_pickle=True``, through the
restricted unpickler of `core.data.humanact12`), holding

* ``joints``: ``(P, T, 22, 3)`` (or ``(T, 22, 3)`` for one person) metres, release order;
  ``joints3d``, ``joints3D``, ``skeleton`` and ``pose`` are accepted as the key too;
* ``label``: class index (int) or name (str); ``action`` / ``y`` accepted too;
* ``fps`` optional (default 30).

Names for integer labels come from ``classes.txt`` (one name a line) in the source folder,
else ``class<k>``. The up axis is detected from head − pelvis unless given.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from core.data.cache import Clip
from core.data.humanact12 import (
    TRUST_PICKLE_OPTION,
    UP_AXIS_OPTION,
    PickleRefusedError,
    restricted_loads,
)
from core.data.sources import Adapter, DataSource, PrepareError, Skipped, limb_clip, register
from core.geometry import detect_up_axis, up_axis_rotation
from core.motion import Motion
from core.npz import read_npz
from core.skeleton import Skeleton

GTA_RELEASE_ORDER = (
    "head_top", "head_center", "neck", "right_clavicle", "right_shoulder", "right_elbow",
    "right_wrist", "left_clavicle", "left_shoulder", "left_elbow", "left_wrist", "spine0",
    "spine1", "spine2", "spine3", "spine4", "right_hip", "right_knee", "right_ankle",
    "left_hip", "left_knee", "left_ankle",
)  # fmt: skip
# Limbs in release indices (parent, child).
GTA_RELEASE_LIMBS = (
    (1, 0), (2, 1), (2, 3), (3, 4), (4, 5), (5, 6), (2, 7), (7, 8), (8, 9), (9, 10),
    (11, 2), (12, 11), (13, 12), (14, 13), (15, 14), (15, 16), (16, 17), (17, 18),
    (15, 19), (19, 20), (20, 21),
)  # fmt: skip
GTA_ROOT = "spine4"
DEFAULT_FPS = 30.0
JOINT_KEYS = ("joints", "joints3d", "joints3D", "skeleton", "pose")
LABEL_KEYS = ("label", "action", "y")


def _build_gta22() -> tuple[Skeleton, tuple[int, ...]]:
    root = GTA_RELEASE_ORDER.index(GTA_ROOT)
    order = (root,) + tuple(i for i in range(len(GTA_RELEASE_ORDER)) if i != root)
    new_of = {old: new for new, old in enumerate(order)}
    parent_of = {child: parent for parent, child in GTA_RELEASE_LIMBS}
    parents = tuple(-1 if old == root else new_of[parent_of[old]] for old in order)
    names = tuple(GTA_RELEASE_ORDER[i] for i in order)
    skeleton = Skeleton(
        name="gta22",
        joint_names=names,
        parents=parents,
        left_joints=tuple(i for i, n in enumerate(names) if n.startswith("left")),
        right_joints=tuple(i for i, n in enumerate(names) if n.startswith("right")),
    )
    return skeleton, order


GTA22, RELEASE_TO_GTA22 = _build_gta22()
"""`GTA22[j]` is release joint `RELEASE_TO_GTA22[j]`."""


class GTAError(ValueError):
    """A GTA Combat sample file does not follow the assumed layout."""


def _first(container, keys, path, what):
    for k in keys:
        if k in container:
            return container[k]
    raise GTAError(f"{path}: no {what} field; expected one of {', '.join(keys)}")


def read_gta_sample(
    path: str | os.PathLike, *, trust_pickle: bool = False
) -> tuple[np.ndarray, object, float]:
    """``(joints (P, T, 22, 3) release order, label, fps)`` of one sample file."""
    path = Path(path)
    if path.suffix.lower() == ".pkl":
        if not trust_pickle:
            raise PickleRefusedError(f"{path}: a pickle can run code when loaded; pass "
                                     "trust_pickle=True (--trust-pickle) to read it")  # fmt: skip
        obj = restricted_loads(path.read_bytes(), str(path))
        if not isinstance(obj, dict):
            raise GTAError(f"{path}: expected a dict, found {type(obj).__name__}")
        joints = _first(obj, JOINT_KEYS, path, "joints")
        label = _first(obj, LABEL_KEYS, path, "label")
        fps = obj.get("fps", DEFAULT_FPS)
    else:
        npz = read_npz(path, GTAError, (), (*JOINT_KEYS, *LABEL_KEYS, "fps"), "GTA .npz file")
        joints = _first(npz, JOINT_KEYS, path, "joints")
        label = _first(npz, LABEL_KEYS, path, "label")
        if joints.dtype.kind not in "fiu" or label.dtype.kind not in "iuUS" or label.size != 1:
            raise GTAError(f"{path}: expected numeric joints and one label, got {joints.dtype} "
                           f"joints and a {label.dtype} {label.shape} label")  # fmt: skip
        label = label.reshape(()).item()
        fps = npz["fps"] if "fps" in npz else DEFAULT_FPS
    try:
        with np.errstate(all="ignore"):
            joints = np.asarray(joints, dtype=np.float64)
        fps = float(np.asarray(fps).reshape(()))
    except (TypeError, ValueError, OverflowError) as exc:
        raise GTAError(f"{path}: unreadable joints or fps ({exc})") from None
    if joints.ndim == 3:
        joints = joints[None]
    if joints.ndim != 4 or joints.shape[2:] != (22, 3) or joints.shape[1] == 0:
        raise GTAError(
            f"{path}: joints have shape {joints.shape}, expected (persons, frames, 22, 3)"
        )
    if not np.isfinite(joints).all():
        raise GTAError(f"{path}: joints hold non-finite values")
    if not 1 <= fps <= 10_000:  # also refuses NaN
        raise GTAError(f"{path}: fps is {fps}, expected a number in 1..10000")
    return joints, label, fps


def read_class_list(folder: str | os.PathLike) -> tuple[str, ...] | None:
    path = Path(folder) / "classes.txt"
    if not path.is_file():
        return None
    return tuple(s.strip() for s in path.read_text(encoding="utf-8").splitlines() if s.strip())


def label_name(label, classes: tuple[str, ...] | None, path) -> str:
    if isinstance(label, bytes):
        label = label.decode("utf-8", "replace")
    if isinstance(label, str | np.str_):
        return str(label)
    try:
        value = int(np.asarray(label).reshape(()))
    except (TypeError, ValueError):
        raise GTAError(f"{path}: label {label!r} is neither a name nor an index") from None
    if classes is None:
        return f"class{value}"
    if not 0 <= value < len(classes):
        raise GTAError(f"{path}: label {value} is outside 0..{len(classes) - 1} (classes.txt)")
    return classes[value]


def gta_motion(
    joints_release: np.ndarray, fps: float, action: str | None, up_axis: str = "auto", source=""
) -> Motion:
    """Release-order joints → a `GTA22` `Motion` in Y-up metres."""
    joints = joints_release[:, :, RELEASE_TO_GTA22]
    if up_axis == "auto":
        head, pelvis = GTA22.index("head_top"), 0
        up_axis = detect_up_axis((joints[:, :, head] - joints[:, :, pelvis]).reshape(-1, 3))
    joints = joints @ up_axis_rotation(up_axis).T
    return Motion(joints.astype(np.float32), GTA22, fps=fps, action=action,
                  metadata={"source": str(source), "up_axis": up_axis})  # fmt: skip


def gta_files(folder: str | os.PathLike, with_pickles: bool = False) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: folder not found")
    suffixes = {".npz", ".pkl"} if with_pickles else {".npz"}
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in suffixes and p.is_file())


# --- the gta data source ------------------------------------------------------------------


def gta_adapter(source: Path, persons: int | None, split: str | None, *,
                trust_pickle: bool = False, up_axis: str = "auto", **_) -> Adapter:  # fmt: skip
    if persons is None or not 2 <= persons <= 5:
        raise PrepareError("gta: pass --persons 2..5 (a cache holds one person count)")
    files = gta_files(source, with_pickles=True)
    if not files:
        raise PrepareError(f"{source}: no .npz or .pkl sample files found")
    classes = read_class_list(source)
    fps_seen: list[float] = []

    def split_of(path: Path) -> str:
        rel = path.relative_to(source).parts
        return rel[0] if len(rel) > 1 and rel[0] in ("train", "test", "val") else "train"

    def run(tick) -> Iterator[Clip | Skipped]:
        for path in files:
            tick(1)
            try:
                joints, label, fps = read_gta_sample(path, trust_pickle=trust_pickle)
                if joints.shape[0] != persons:
                    yield Skipped(str(path), f"{joints.shape[0]} persons (this cache: {persons})")
                    continue
                name = label_name(label, classes, path)
                if fps_seen and abs(fps - fps_seen[0]) > 1e-6:
                    raise ValueError(f"{path}: {fps:g} fps, other samples have {fps_seen[0]:g}")
                fps_seen.append(fps)
                motion = gta_motion(joints, fps, name, up_axis, path)
            except (ValueError, OSError) as exc:
                yield Skipped(str(path), str(exc))
                continue
            yield limb_clip(
                motion, str(path.relative_to(source).with_suffix("")), split_of(path), name
            )

    return Adapter(
        dataset="gta", name=f"gta-{persons}p", skeleton=GTA22, representation="limbs",
        persons=persons, fps=30.0, total=len(files), unit="file", run=run,
        source_files=lambda: files + ([source / "classes.txt"] if classes else []),
        class_names=None, options={"up_axis": up_axis, "layout": "assumed (see docs/datasets.md)"},
    )  # fmt: skip


register(
    DataSource(
        name="gta",
        description="GTA Combat multi-person samples (.npz, or .pkl with --trust-pickle)",
        options=(TRUST_PICKLE_OPTION, UP_AXIS_OPTION),
        adapter=gta_adapter,
        persons_help="2..5 (required)",
    )
)
