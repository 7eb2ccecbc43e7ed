"""Which generator the lab samples from: model sources, loading, and a one-line summary.

A model source is a string: ``"default:P"`` for the embedded default model for P persons
(`core.sampling.DEFAULT_MODELS`), or the path of a model file (``.safetensors`` beside its
``.json``). Sources are what the settings remember and what the model chooser lists.
"""

from __future__ import annotations

from pathlib import Path

from core.checkpoint import CheckpointError
from core.sampling import MotionSampler, SamplingError, available_default_persons

DEFAULT_PREFIX = "default:"


class ModelLoadError(ValueError):
    """A model source that cannot be loaded; the message names the file and the reason."""


def default_source(persons: int) -> str:
    return f"{DEFAULT_PREFIX}{persons}"


def default_persons(source: str) -> int | None:
    """P for ``"default:P"``, None for a file source."""
    if source.startswith(DEFAULT_PREFIX):
        try:
            return int(source[len(DEFAULT_PREFIX) :])
        except ValueError:
            return None
    return None


def is_default(source: str) -> bool:
    return default_persons(source) is not None


def load_model(source: str) -> MotionSampler:
    """Load a model source; raises `ModelLoadError` saying what is wrong."""
    persons = default_persons(source)
    try:
        if persons is not None:
            return MotionSampler.load_default(persons)
        return MotionSampler.load(source)
    except (CheckpointError, SamplingError, OSError) as exc:
        raise ModelLoadError(str(exc)) from None


def display_name(source: str) -> str:
    persons = default_persons(source)
    if persons is not None:
        return f"Default · {persons} person{'s' if persons != 1 else ''}"
    return Path(source).name


def describe(sampler: MotionSampler) -> str:
    """A short multi-line summary: data set, persons, classes, frames, training iteration."""
    info = sampler.info
    lines = [
        f"data set: {info.get('dataset', 'unknown')}",
        f"persons: {sampler.persons}   frames: {sampler.config.frames}   fps: {sampler.fps:g}",
        f"classes ({len(sampler.class_names)}): {', '.join(sampler.class_names)}",
    ]
    if "iteration" in info:
        lines.append(f"iteration: {info['iteration']}")
    return "\n".join(lines)


def person_choices(loaded: MotionSampler | None) -> list[int]:
    """The person counts offered: those of the default models and of the loaded model."""
    counts = set(available_default_persons())
    if loaded is not None:
        counts.add(loaded.persons)
    return sorted(counts)
