"""Checks of user input that need neither torch nor a loaded model.

The seed range (0..2^31-1), the person counts of the embedded default models and the
shape of a model file's path. `core.sampling` and `core.checkpoint` use these functions,
and the front-ends call them before any heavy import, so a bad ``--seed``, ``--persons``
or ``--checkpoint`` fails at once with the same message everywhere. This module imports
only the standard library.
"""

from __future__ import annotations

import numbers
import os
from pathlib import Path

RESOURCES = Path(__file__).resolve().parent.parent / "resources"
DEFAULT_MODELS = {p: RESOURCES / f"actformer_synthetic_{p}p.safetensors" for p in (1, 2, 3, 4, 5)}
MAX_SEED = 2**31 - 1
MODEL_SUFFIX = ".safetensors"


class SamplingError(ValueError):
    """A request the model cannot serve (unknown action, person count, length-scales...)."""


class ModelPathError(ValueError):
    """A path that cannot name a model file (another kind of file)."""


def check_seed(seed: int, name: str = "seed") -> int:
    """``seed`` as an int in 0..2^31-1; raises `SamplingError` naming the field otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise SamplingError(f"{name} must be an integer, got {seed!r}")
    if not 0 <= int(seed) <= MAX_SEED:
        raise SamplingError(f"{name} must be between 0 and {MAX_SEED}, got {seed}")
    return int(seed)


def available_default_persons() -> list[int]:
    """The person counts that have an embedded default model."""
    return [p for p, path in DEFAULT_MODELS.items() if path.exists()]


def default_model_path(persons: int) -> Path:
    """The embedded default model for ``persons``; `SamplingError` lists the shipped ones."""
    available = available_default_persons()
    if persons not in available:
        raise SamplingError(
            f"no default model for {persons} person(s); default models exist for "
            f"{', '.join(map(str, available)) or 'none'}"
        )
    return DEFAULT_MODELS[persons]


def model_file_path(path: str | os.PathLike) -> Path:
    """The ``.safetensors`` file that ``path`` names: the file itself, its ``.json``
    description, the name without a suffix, or a run folder (its ``model.safetensors``);
    whether it exists is the loader's check. Another kind of file raises `ModelPathError`
    naming the path (``README.md: not a model file (.safetensors expected)``)."""
    given = Path(path)
    if given.is_dir():
        return given / f"model{MODEL_SUFFIX}"
    if given.suffix.lower() not in (MODEL_SUFFIX, ".json", ""):
        raise ModelPathError(f"{path}: not a model file ({MODEL_SUFFIX} expected)")
    return given.with_suffix(MODEL_SUFFIX)
