"""`Motion`: the one currency between data, models, metrics, viewers and export.

The project's motion file is an ``.npz`` with ``joints (P, T, J, 3)`` float32 in metres with
Y up, ``fps``, ``joint_names``, ``parents``, ``action`` and ``seed`` (``-1`` when not sampled).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.atomic import atomic_path
from core.npz import read_npz
from core.skeleton import Skeleton


class MotionFileError(ValueError):
    """A motion file is missing, unreadable or does not follow the project's layout."""


@dataclass
class Motion:
    """Joint positions of one clip.

    Attributes:
        joints: ``(persons, frames, joints, 3)`` float32, metres, Y up.
        skeleton: the joint hierarchy the positions follow.
        fps: frames per second.
        action: action label name, or ``None``.
        seed: the sampling seed for generated clips, ``None`` for real data.
        metadata: free-form extras (source file, style...).
    """

    joints: np.ndarray
    skeleton: Skeleton
    fps: float = 30.0
    action: str | None = None
    seed: int | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.joints = np.asarray(self.joints, dtype=np.float32)
        if self.joints.ndim != 4 or self.joints.shape[-1] != 3:
            raise ValueError(
                f"Motion.joints: expected shape (persons, frames, joints, 3), got {self.joints.shape}"
            )
        if self.joints.shape[2] != self.skeleton.num_joints:
            raise ValueError(
                f"Motion.joints has {self.joints.shape[2]} joints, skeleton "
                f"{self.skeleton.name!r} has {self.skeleton.num_joints}"
            )

    @property
    def num_persons(self) -> int:
        return self.joints.shape[0]

    @property
    def num_frames(self) -> int:
        return self.joints.shape[1]

    def save_npz(self, path: str | os.PathLike) -> None:
        """Write the project's motion file atomically."""
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                np.savez(
                    f,
                    joints=self.joints,
                    fps=np.float32(self.fps),
                    joint_names=np.array(self.skeleton.joint_names),
                    parents=np.array(self.skeleton.parents, dtype=np.int32),
                    skeleton_name=np.array(self.skeleton.name),
                    action=np.array(self.action or ""),
                    seed=np.int64(-1 if self.seed is None else self.seed),
                )

    @classmethod
    def load_npz(cls, path: str | os.PathLike) -> Motion:
        """Read the project's motion file (no pickles are ever loaded). Every field is read
        and checked here (`core.npz.read_npz`): any damage raises `MotionFileError` naming
        the file and the field."""
        path = Path(path)
        data = read_npz(path, MotionFileError, _REQUIRED, _OPTIONAL, "motion file (.npz)")
        joints = data["joints"]
        if joints.dtype.kind not in "fiu" or joints.ndim != 4 or joints.shape[-1] != 3:
            raise MotionFileError(f"{path}: field 'joints': expected (persons, frames, joints, 3) "
                                  f"numbers, got {joints.dtype} {joints.shape}")  # fmt: skip
        if joints.shape[0] < 1 or joints.shape[1] < 1:
            raise MotionFileError(f"{path}: field 'joints': expected at least one person and "
                                  f"one frame, got shape {joints.shape}")  # fmt: skip
        with np.errstate(all="ignore"):
            joints = joints.astype(np.float32)
        if not np.isfinite(joints).all():
            raise MotionFileError(f"{path}: field 'joints': expected finite float32 positions "
                                  "(NaN, infinite or too large values found)")  # fmt: skip
        names = data["joint_names"]
        if names.dtype.kind not in "US" or names.ndim != 1:
            raise MotionFileError(f"{path}: field 'joint_names': expected a list of names, got "
                                  f"{names.dtype} {names.shape}")  # fmt: skip
        parents = data["parents"]
        if parents.dtype.kind not in "iu" or parents.ndim != 1:
            raise MotionFileError(f"{path}: field 'parents': expected a list of integers, got "
                                  f"{parents.dtype} {parents.shape}")  # fmt: skip
        name = _scalar_text(data, "skeleton_name", path) or "custom"
        names = tuple(str(n) for n in names.tolist())
        parents = tuple(int(p) for p in parents.tolist())
        try:
            skeleton = Skeleton(name, names, parents)
        except ValueError as exc:
            raise MotionFileError(f"{path}: field 'parents': {exc}") from None
        from core.skeleton import BUILTIN_SKELETONS

        builtin = BUILTIN_SKELETONS.get(name)
        if builtin is not None and builtin.parents == parents and builtin.joint_names == names:
            skeleton = builtin
        seed = _scalar_number(data, "seed", path, "iu", -1)
        if not -1 <= seed < 2**63:
            raise MotionFileError(f"{path}: field 'seed': expected an integer ≥ -1, got {seed}")
        fps = float(_scalar_number(data, "fps", path, "fiu", 30.0))
        if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
            raise MotionFileError(f"{path}: field 'fps': expected a number in (0, {MAX_FPS}], "
                                  f"got {fps}")  # fmt: skip
        action = _scalar_text(data, "action", path)
        try:
            return cls(
                joints=joints,
                skeleton=skeleton,
                fps=fps,
                action=action or None,
                seed=None if seed < 0 else int(seed),
            )
        except ValueError as exc:
            raise MotionFileError(f"{path}: field 'joints': {exc}") from None


MAX_FPS = 10_000.0
_REQUIRED = ("joints", "joint_names", "parents")
_OPTIONAL = ("fps", "skeleton_name", "action", "seed")


def _scalar_text(data: dict, key: str, path: Path) -> str:
    if key not in data:
        return ""
    value = data[key]
    if value.dtype.kind not in "US" or value.shape != ():
        raise MotionFileError(f"{path}: field {key!r}: expected one string, got {value.dtype} "
                              f"{value.shape}")  # fmt: skip
    text = value.item()
    return text.decode("latin-1") if isinstance(text, bytes) else str(text)


def _scalar_number(data: dict, key: str, path: Path, kinds: str, default):
    if key not in data:
        return default
    value = data[key]
    if value.dtype.kind not in kinds or value.size != 1:
        raise MotionFileError(f"{path}: field {key!r}: expected one number, got {value.dtype} "
                              f"{value.shape}")  # fmt: skip
    return value.reshape(()).item()
