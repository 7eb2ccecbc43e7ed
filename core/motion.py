"""`Motion`: the one currency between data, models, metrics, viewers and export.

The project's motion file is an ``.npz`` with ``joints (P, T, J, 3)`` float32 in metres with
Y up, ``fps``, ``joint_names``, ``parents``, ``action`` and ``seed`` (``-1`` when not sampled).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.atomic import atomic_path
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
        """Read the project's motion file (no pickles are ever loaded)."""
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise MotionFileError(f"{path}: file not found") from None
        except Exception as exc:  # noqa: BLE001 - numpy raises many types for bad zips
            raise MotionFileError(f"{path}: not a readable .npz file ({exc})") from None
        with data:
            for key in ("joints", "joint_names", "parents"):
                if key not in data.files:
                    raise MotionFileError(
                        f"{path}: missing field {key!r}; expected joints, fps, joint_names, parents"
                    )
            names = tuple(str(n) for n in data["joint_names"])
            parents = tuple(int(p) for p in data["parents"])
            name = str(data["skeleton_name"]) if "skeleton_name" in data.files else "custom"
            try:
                skeleton = Skeleton(name, names, parents)
            except ValueError as exc:
                raise MotionFileError(f"{path}: field 'parents': {exc}") from None
            from core.skeleton import BUILTIN_SKELETONS

            builtin = BUILTIN_SKELETONS.get(name)
            if builtin is not None and builtin.parents == parents and builtin.joint_names == names:
                skeleton = builtin
            seed = int(data["seed"]) if "seed" in data.files else -1
            action = str(data["action"]) if "action" in data.files else ""
            try:
                return cls(
                    joints=data["joints"],
                    skeleton=skeleton,
                    fps=float(data["fps"]) if "fps" in data.files else 30.0,
                    action=action or None,
                    seed=None if seed < 0 else seed,
                )
            except ValueError as exc:
                raise MotionFileError(f"{path}: field 'joints': {exc}") from None
