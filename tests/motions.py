"""Hand-made clips for tests: procedural NTU-25 walkers (no model, no data set)."""

from __future__ import annotations

import numpy as np

from core.motion import Motion
from core.skeleton import NTU25

# NTU-25 rest pose in metres, Y up, facing +Z (so the body's left is +X).
_REST = {
    "SpineBase": (0.0, 1.00, 0.0),
    "SpineMid": (0.0, 1.25, 0.0),
    "SpineShoulder": (0.0, 1.45, 0.0),
    "Neck": (0.0, 1.52, 0.0),
    "Head": (0.0, 1.65, 0.0),
    "ShoulderLeft": (0.18, 1.42, 0.0),
    "ElbowLeft": (0.20, 1.15, 0.0),
    "WristLeft": (0.22, 0.92, 0.0),
    "HandLeft": (0.22, 0.85, 0.0),
    "HandTipLeft": (0.22, 0.78, 0.0),
    "ThumbLeft": (0.19, 0.84, 0.03),
    "HipLeft": (0.10, 0.95, 0.0),
    "KneeLeft": (0.10, 0.52, 0.0),
    "AnkleLeft": (0.10, 0.08, 0.0),
    "FootLeft": (0.10, 0.03, 0.10),
}
for _name, (_x, _y, _z) in list(_REST.items()):
    if "Left" in _name:
        _REST[_name.replace("Left", "Right")] = (-_x, _y, _z)

_LEG = ("Knee", "Ankle", "Foot")
_ARM = ("Elbow", "Wrist", "Hand", "HandTip", "Thumb")


def _swing(points: np.ndarray, pivot: int, chain: list[int], angle: float) -> None:
    """Rotate ``points[chain]`` (J, 3) about the X axis through ``points[pivot]``, in place."""
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    points[chain] = (points[chain] - points[pivot]) @ rot.T + points[pivot]


def walking_motion(
    persons: int = 2, frames: int = 30, fps: float = 30.0, action: str = "walking"
) -> Motion:
    """Persons walking side by side along +Z at 1.2 m/s; joints ``(P, T, 25, 3)``."""
    idx = NTU25.index
    rest = np.array([_REST[n] for n in NTU25.joint_names], dtype=np.float64)
    joints = np.empty((persons, frames, NTU25.num_joints, 3), dtype=np.float32)
    for p in range(persons):
        for t in range(frames):
            phase = 2 * np.pi * t / 30.0 + p  # one stride a second, persons out of step
            pose = rest.copy()
            for side, sign in (("Left", 1.0), ("Right", -1.0)):
                swing = sign * 0.45 * np.sin(phase)
                _swing(pose, idx(f"Hip{side}"), [idx(j + side) for j in _LEG], -swing)
                _swing(pose, idx(f"Shoulder{side}"), [idx(j + side) for j in _ARM], swing)
            pose += (1.0 * p, 0.02 * abs(np.sin(phase)), 1.2 * t / fps)
            joints[p, t] = pose
    return Motion(joints=joints, skeleton=NTU25, fps=fps, action=action, seed=0)
