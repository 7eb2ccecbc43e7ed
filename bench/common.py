"""Shared pieces of the benchmarks: the paper's NTU shapes, a random data set, machine info."""

from __future__ import annotations

import json
import math
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from core.data.dataset import MotionDataset
from core.geometry import axis_angle_to_matrix, forward_kinematics
from core.hardware import cpu_capabilities
from core.motion import Motion
from core.representations import bone_lengths, rest_offsets_from_joints
from core.skeleton import NTU25

FPS = 30.0


@dataclass(frozen=True)
class BenchConfig:
    """One of the paper's NTU RGB+D 120 settings (25-joint skeleton, T = 60)."""

    name: str
    persons: int
    classes: int
    frames: int = 60


CONFIGS = {
    "ntu1p": BenchConfig("ntu1p", persons=1, classes=94),
    "ntu2p": BenchConfig("ntu2p", persons=2, classes=26),
}

# A plausible standing NTU-25 pose (metres, Y up, facing +Z, the body's left is +X).
# Right-side joints mirror the left ones.
_LEFT_AND_CENTRE = {
    "SpineBase": (0.0, 0.95, 0.0),
    "SpineMid": (0.0, 1.20, -0.01),
    "SpineShoulder": (0.0, 1.42, -0.01),
    "Neck": (0.0, 1.50, 0.0),
    "Head": (0.0, 1.62, 0.02),
    "ShoulderLeft": (0.17, 1.40, -0.01),
    "ElbowLeft": (0.19, 1.13, -0.03),
    "WristLeft": (0.21, 0.90, 0.0),
    "HandLeft": (0.21, 0.83, 0.01),
    "HandTipLeft": (0.21, 0.75, 0.02),
    "ThumbLeft": (0.18, 0.82, 0.04),
    "HipLeft": (0.09, 0.92, 0.0),
    "KneeLeft": (0.10, 0.50, 0.02),
    "AnkleLeft": (0.10, 0.09, -0.01),
    "FootLeft": (0.10, 0.02, 0.11),
}


def rest_pose() -> torch.Tensor:
    """``(25, 3)`` float64 NTU-25 rest pose in `NTU25` joint order."""
    pose = dict(_LEFT_AND_CENTRE)
    for name, (x, y, z) in _LEFT_AND_CENTRE.items():
        if "Left" in name:
            pose[name.replace("Left", "Right")] = (-x, y, z)
    return torch.tensor([pose[n] for n in NTU25.joint_names], dtype=torch.float64)


def rest_bone_lengths() -> list[float]:
    """Bone length of every NTU-25 joint in the rest pose (0 for the root)."""
    return bone_lengths(rest_pose()[None, None], NTU25)[0].tolist()


def random_dataset(
    config: BenchConfig,
    clips_per_class: int = 2,
    min_frames: int = 60,
    max_frames: int = 100,
    seed: int = 0,
) -> MotionDataset:
    """Smooth random joint rotations through forward kinematics: valid limbs, fixed bones.

    ``clips_per_class × classes`` clips of ``min_frames..max_frames`` frames, label
    ``i % classes`` for clip i.
    """
    g = torch.Generator().manual_seed(seed)
    offsets = rest_offsets_from_joints(rest_pose(), NTU25)
    p, j = config.persons, NTU25.num_joints
    motions, labels = [], []
    for i in range(clips_per_class * config.classes):
        frames = int(torch.randint(min_frames, max_frames + 1, (1,), generator=g))
        t = torch.arange(frames, dtype=torch.float64)[None, :, None, None] / FPS
        amplitude = torch.randn(p, 1, j, 3, generator=g, dtype=torch.float64) * 0.3
        frequency = 0.3 + 1.2 * torch.rand(p, 1, j, 3, generator=g, dtype=torch.float64)
        phase = 2 * math.pi * torch.rand(p, 1, j, 3, generator=g, dtype=torch.float64)
        rotations = axis_angle_to_matrix(amplitude * torch.sin(2 * math.pi * frequency * t + phase))
        start = torch.randn(p, 1, 3, generator=g, dtype=torch.float64)
        velocity = torch.randn(p, 1, 3, generator=g, dtype=torch.float64) * 0.5
        root = start + velocity * t[..., 0, 0, None]
        joints = forward_kinematics(rotations, offsets, root, NTU25)
        motions.append(Motion(joints.float().numpy(), NTU25, FPS))
        labels.append(i % config.classes)
    names = tuple(f"action{c:03d}" for c in range(config.classes))
    return MotionDataset.from_motions(f"bench-{config.name}", motions, labels, names)


def processor_name(device: torch.device) -> dict[str, str]:
    """``{"cpu": model}`` (from /proc/cpuinfo where there is one) or ``{"gpu": name}``."""
    if device.type == "cuda":
        return {"gpu": torch.cuda.get_device_name(device)}
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name"):
                return {"cpu": line.split(":", 1)[1].strip()}
    return {"cpu": platform.processor() or platform.machine()}


def machine_facts(device: torch.device) -> dict:
    """What a figure was measured on: device, threads, torch and Python versions, processor,
    and the CPU's bf16-related capabilities (`core.hardware.cpu_capabilities`)."""
    return {
        "device": str(device),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": sys.version.split()[0],
        **processor_name(device),
        "cpu_capabilities": cpu_capabilities().to_dict(),
    }


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed_ms(fn, device: torch.device) -> float:
    """Wall-clock milliseconds of ``fn()``, with the device drained before and after."""
    synchronize(device)
    start = time.perf_counter()
    fn()
    synchronize(device)
    return (time.perf_counter() - start) * 1000.0


def summary(times_ms: list[float]) -> dict[str, float]:
    return {
        "median": statistics.median(times_ms),
        "min": min(times_ms),
        "max": max(times_ms),
    }


def add_window_arguments(parser, samples: int) -> None:
    """``--samples``, ``--seed``, ``--data-seed`` (synthetic data seed of the real windows;
    1: the held-out one) and ``--threads`` (default 1), for the sample-statistics scripts."""
    parser.add_argument("--samples", type=int, default=samples)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data-seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1)


def real_windows(persons: int, frames: int, samples: int, data_seed: int, seed: int):
    """``samples`` random ``frames``-long windows of the synthetic data of ``persons``,
    data seed ``data_seed``: ``(motion (N, P, T, V, C), labels (N,))``."""
    from core.data.dataset import load_dataset
    from core.training import WindowSampler

    dataset = load_dataset("synthetic", persons, data_seed)
    return WindowSampler(dataset, frames=frames, seed=seed).sample(samples)


def set_threads(threads: int | None) -> None:
    if threads is not None:
        if threads < 1:
            raise SystemExit(f"--threads must be ≥ 1, got {threads}")
        torch.set_num_threads(threads)


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def emit(result: dict) -> None:
    """The result, as one JSON line: the last line of stdout."""
    print(json.dumps(result), flush=True)
