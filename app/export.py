"""Writing the clip on screen to files: the project's ``.npz`` and, where available, BVH.

A clip of k samples (grid mode) writes one file per sample: ``name.npz`` for one sample,
``name-seed7.npz``, ``name-seed8.npz``, … for several. BVH comes from ``core.export.bvh``
when that module exists and offers a ``write_bvh(motion, path)``-like function; its exact rig
(helper joints ``<Parent>_to_<Child>``, every joint position reproduced) unless ``rig="plain"``
is asked for (docs/export.md).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from core.motion import Motion

MotionWriter = Callable[[Motion, Path], object]
_BVH_FUNCTIONS = ("write_bvh", "save_bvh", "export_bvh")


def bvh_writer(rig: str = "exact") -> tuple[MotionWriter | None, str]:
    """``(writer, "")`` if BVH export is available, else ``(None, reason)``; ``rig`` is
    passed to writers that take one (``"exact"`` or ``"plain"``)."""
    try:
        module = importlib.import_module("core.export.bvh")
    except ImportError:
        return None, "BVH export is not available yet (core.export.bvh is missing)"
    except Exception as exc:  # noqa: BLE001 - a module that fails to import is "not available"
        return None, f"BVH export is not available: core.export.bvh failed to import ({exc})"
    for name in _BVH_FUNCTIONS:
        writer = getattr(module, name, None)
        if callable(writer):
            if "rig" in inspect.signature(writer).parameters:
                writer = functools.partial(writer, rig=rig)
            return writer, ""
    return None, f"BVH export is not available: core.export.bvh has none of {_BVH_FUNCTIONS}"


def sample_paths(path: str | os.PathLike, samples: Sequence[Motion]) -> list[Path]:
    """Where each sample goes: ``path`` itself for one, ``stem-seedN`` + suffix for several."""
    path = Path(path)
    if len(samples) == 1:
        return [path]
    names = []
    for i, motion in enumerate(samples):
        tag = f"seed{motion.seed}" if motion.seed is not None else f"{i}"
        if "blend" in motion.metadata:
            tag += f"-to{motion.metadata['seed_b']}-{motion.metadata['blend']:.2f}"
        names.append(path.with_name(f"{path.stem}-{tag}{path.suffix}"))
    return names


def export_motions(
    samples: Sequence[Motion], path: str | os.PathLike, writer: MotionWriter | None = None
) -> list[Path]:
    """Write every sample (``Motion.save_npz`` unless ``writer`` is given); returns the files
    written (a writer that returns a list of paths, such as one BVH file per person, adds
    those)."""
    written: list[Path] = []
    for motion, target in zip(samples, sample_paths(path, samples), strict=True):
        if writer is None:
            motion.save_npz(target)
            written.append(target)
        else:
            result = writer(motion, target)
            if isinstance(result, list):
                written.extend(Path(p) for p in result)
            else:
                written.append(target)
    return written
