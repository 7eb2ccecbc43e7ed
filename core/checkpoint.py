"""Checkpoint files: safetensors tensors + JSON metadata, always written atomically.

Two kinds:

* a *model* (``NAME.safetensors`` + ``NAME.json``): the generator weights and everything
  needed to sample from it (config, class names, skeleton, bone lengths, fps).
* a *training state* (``training_state.safetensors``): generator, discriminator, both
  optimisers and the random-number states, with JSON metadata inside the safetensors header.

Nothing is ever unpickled.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from core.atomic import atomic_path, write_text_atomic

MODEL_FORMAT = "actformer-lab/generator"
MODEL_FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or not what the caller expected."""


MAX_JSON_DEPTH = 64  # deeper nesting is refused before parsing (no description needs it)
_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"')
_BRACKETS = re.compile(r"[\[\]{}]")


def _refuse_constant(name: str):
    raise ValueError(f"non-finite number {name} is not allowed")


def parse_json(text: str, where: str) -> object:
    """``json.loads`` for the project's descriptions: NaN and Infinity literals, nesting
    deeper than `MAX_JSON_DEPTH` and malformed text raise `CheckpointError` naming ``where``."""
    brackets = _BRACKETS.findall(_STRINGS.sub("", text))
    depth = itertools.accumulate(1 if b in "[{" else -1 for b in brackets)
    if max(depth, default=0) > MAX_JSON_DEPTH:
        raise CheckpointError(f"{where}: JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except (ValueError, RecursionError) as exc:
        raise CheckpointError(f"{where}: not valid JSON ({exc})") from None


def save_tensors(path: str | os.PathLike, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    """Write ``tensors`` with ``meta`` (JSON) in the safetensors header, atomically."""
    tensors = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={"json": json.dumps(meta)})


def load_tensors(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], dict]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        tensors = load_file(str(path))
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            header = f.metadata() or {}
    except (SafetensorError, OSError, ValueError, MemoryError, OverflowError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from None
    meta = parse_json(header.get("json", "{}"), f"{path} (header metadata)")
    if not isinstance(meta, dict):
        raise CheckpointError(
            f"{path}: header metadata is {type(meta).__name__}, expected an object"
        )
    return tensors, meta


def flatten_state(prefix: str, state: dict) -> tuple[dict[str, torch.Tensor], object]:
    """Split a nested state dict into flat tensors and a JSON-able skeleton of the rest."""
    tensors: dict[str, torch.Tensor] = {}

    def walk(path: str, value):
        if isinstance(value, torch.Tensor):
            tensors[path] = value
            return {"__tensor__": path}
        if isinstance(value, dict):
            return {"__dict__": [[k, walk(f"{path}.{k}", v)] for k, v in value.items()]}
        if isinstance(value, (list, tuple)):
            return [walk(f"{path}.{i}", v) for i, v in enumerate(value)]
        return value

    return tensors, walk(prefix, state)


def unflatten_state(tensors: dict[str, torch.Tensor], layout):
    """Inverse of `flatten_state`."""
    if isinstance(layout, dict) and "__tensor__" in layout:
        return tensors[layout["__tensor__"]]
    if isinstance(layout, dict) and "__dict__" in layout:
        return {k: unflatten_state(tensors, v) for k, v in layout["__dict__"]}
    if isinstance(layout, list):
        return [unflatten_state(tensors, v) for v in layout]
    return layout


def save_model(path: str | os.PathLike, generator: torch.nn.Module, info: dict) -> None:
    """Write ``PATH.safetensors`` (weights) and ``PATH.json`` (``info`` + format tag)."""
    path = Path(path).with_suffix(".safetensors")
    meta = {"format": MODEL_FORMAT, "version": MODEL_FORMAT_VERSION, **info}
    save_tensors(path, generator.state_dict(), {"format": MODEL_FORMAT})
    write_text_atomic(path.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")


def load_model_files(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a model written by `save_model` (path to the .safetensors, the .json or a run dir)."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.safetensors"
    path = path.with_suffix(".safetensors")
    info_path = path.with_suffix(".json")
    if not info_path.is_file():
        raise CheckpointError(
            f"{info_path}: model description (JSON) not found next to {path.name}"
        )
    try:
        text = info_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{info_path}: cannot read the model description ({exc})") from None
    info = parse_json(text, str(info_path))
    if not isinstance(info, dict):
        raise CheckpointError(f"{info_path}: expected a JSON object, got {type(info).__name__}")
    if info.get("format") != MODEL_FORMAT:
        raise CheckpointError(
            f"{info_path}: field 'format' is {info.get('format')!r}, expected {MODEL_FORMAT!r}"
        )
    check_model_description(info, str(info_path))
    tensors, _ = load_tensors(path)
    for key, tensor in tensors.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise CheckpointError(f"{path}: tensor {key!r} holds NaN or infinite values")
    return tensors, info


def _field_error(where: str, field: str, expected: str, value) -> CheckpointError:
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    return CheckpointError(f"{where}: field {field!r} must be {expected}, got {shown}")


MAX_GENERATOR_SIZE = 1 << 16  # bound for every integer of a generator config (depth: 256)


def check_model_description(info: dict, where: str) -> None:
    """The fields a sampler reads, with their types and ranges, or `CheckpointError`."""
    names = info.get("class_names")
    if not (isinstance(names, list) and names and all(isinstance(n, str) and n for n in names)):
        raise _field_error(where, "class_names", "a non-empty list of names", names)
    fps = info.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= 10_000:
        raise _field_error(where, "fps", "a number in (0, 10000]", fps)
    lengths = info.get("bone_lengths")
    if not (
        isinstance(lengths, list)
        and lengths
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
            for v in lengths
        )
    ):
        raise _field_error(where, "bone_lengths", "a list of finite lengths ≥ 0", lengths)
    if not isinstance(info.get("skeleton"), dict):
        raise _field_error(where, "skeleton", "an object", info.get("skeleton"))
    model = info.get("model", "actformer")
    if not isinstance(model, str) or not model:
        raise _field_error(where, "model", "the name of a model kind", model)
    # ActFormer files keep their config under "generator", the other kinds under "model_config"
    section = "generator" if model == "actformer" else "model_config"
    generator = info.get(section)
    if not isinstance(generator, dict):
        raise _field_error(where, section, f"an object (the {model} config)", generator)
    for key, value in generator.items():
        if isinstance(value, int) and not isinstance(value, bool):
            limit = 256 if key in ("depth", "layers") else MAX_GENERATOR_SIZE
            if not 0 <= value <= limit:
                raise _field_error(where, f"{section}.{key}", f"an integer in 0..{limit}", value)
        elif isinstance(value, float) and not math.isfinite(value):
            raise _field_error(where, f"{section}.{key}", "a finite number", value)
