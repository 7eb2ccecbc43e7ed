"""Which generator the lab samples from: model sources, loading, and a one-line summary.

A model source is a string: ``"default:P"`` for the embedded default model for P persons
(`core.sampling.DEFAULT_MODELS`), or the path of a model file (``.safetensors`` beside its
``.json``). Sources are what the settings remember and what the model chooser lists.

A file of any model kind (ActFormer or a baseline: the ``model`` field of its ``.json``) is
a source like any other; `model_summary` reads what the choosers need (kind, persons,
actions) from the description alone, without loading the weights, and
`incompatibility` says why one model cannot be compared with another.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from core.checkpoint import CheckpointError, parse_json
from core.sampling import (
    MotionSampler,
    SamplingError,
    available_default_persons,
    default_model_path,
)

DEFAULT_PREFIX = "default:"
# How each kind is named in the choosers (the registry's names are `core.models.kinds.KINDS`).
KIND_LABELS = {"actformer": "ActFormer", "action2motion": "Action2Motion", "actor": "ACTOR",
               "csgn": "CSGN"}  # fmt: skip
# File names a training run gives every model: shown with their folder to tell them apart.
GENERIC_NAMES = ("model.safetensors",)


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
    """``Default · 2 persons``; a file by its name (with its run folder for
    ``model.safetensors``), plus its kind when it is not ActFormer (``tiny.safetensors ·
    ACTOR``)."""
    persons = default_persons(source)
    if persons is not None:
        return f"Default · {persons} person{'s' if persons != 1 else ''}"
    path = Path(source)
    name = f"{path.parent.name}/{path.name}" if path.name in GENERIC_NAMES else path.name
    try:
        kind = model_summary(source).kind
    except ModelLoadError:
        return name
    return name if kind == "actformer" else f"{name} · {KIND_LABELS.get(kind, kind)}"


@dataclass(frozen=True)
class ModelSummary:
    """What a model file describes about itself: its kind, persons, actions, data set."""

    kind: str
    persons: int
    class_names: tuple[str, ...]
    dataset: str = ""

    @classmethod
    def of(cls, sampler: MotionSampler) -> ModelSummary:
        return cls(sampler.kind.name, sampler.persons, tuple(sampler.class_names),
                   str(sampler.info.get("dataset", "")))  # fmt: skip


def model_summary(source: str) -> ModelSummary:
    """The `ModelSummary` of a source from its ``.json`` description alone (no weights are
    read); raises `ModelLoadError` naming the file when it cannot be read."""
    persons = default_persons(source)
    path = default_model_path(persons) if persons is not None else Path(source)
    if path.is_dir():
        path = path / "model.safetensors"
    info_path = path.with_suffix(".json")
    try:
        stat = os.stat(info_path)
    except OSError as exc:
        raise ModelLoadError(
            f"{info_path}: cannot read the model description ({exc.strerror})"
        ) from None
    return _summary(str(info_path), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=64)
def _summary(info_path: str, _mtime_ns: int, _size: int) -> ModelSummary:
    try:
        info = parse_json(Path(info_path).read_text(encoding="utf-8"), info_path)
        kind = info.get("model", "actformer")  # as `core.checkpoint.check_model_description`
        section = info["generator"] if kind == "actformer" else info["model_config"]
        return ModelSummary(str(kind), int(section.get("persons", 1)),
                            tuple(str(n) for n in info["class_names"]),
                            str(info.get("dataset", "")))  # fmt: skip
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ModelLoadError(f"{info_path}: not a model description ({exc})") from None


def incompatibility(candidate: ModelSummary, reference: ModelSummary) -> str | None:
    """Why ``candidate`` (model B) cannot be compared with ``reference`` (model A), in a few
    words (``"1 person, A has 2"``), or None when it can: same persons and actions."""
    if candidate.persons != reference.persons:
        return (f"{candidate.persons} person{'s' if candidate.persons != 1 else ''}, "
                f"A has {reference.persons}")  # fmt: skip
    if set(candidate.class_names) != set(reference.class_names):
        missing = [n for n in reference.class_names if n not in candidate.class_names]
        extra = [n for n in candidate.class_names if n not in reference.class_names]
        parts = []
        if missing:
            parts.append(f"lacks {_listed(missing)}")
        if extra:
            parts.append(f"has {_listed(extra)} that A lacks")
        return "other actions: " + ", ".join(parts)
    return None


def _listed(names: list[str], most: int = 3) -> str:
    shown = ", ".join(names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")


def describe(sampler: MotionSampler) -> str:
    """A short multi-line summary: kind, data set, persons, classes, frames, training
    iteration."""
    info = sampler.info
    kind = sampler.kind.name
    lines = [
        f"model: {KIND_LABELS.get(kind, kind)}   data set: {info.get('dataset', 'unknown')}",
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
