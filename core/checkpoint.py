"""Checkpoint files: safetensors tensors + JSON metadata, always written atomically.

Two kinds:

* a *model* (``NAME.safetensors`` + ``NAME.json``): the generator weights and everything
  needed to sample from it (config, class names, skeleton, bone lengths, fps).
* a *training state* (``training_state.safetensors``): generator, discriminator, both
  optimisers and the random-number states, with JSON metadata inside the safetensors header.

Nothing is ever unpickled.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from core.atomic import atomic_path, write_text_atomic

MODEL_FORMAT = "actformer-lab/generator"
MODEL_FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or not what the caller expected."""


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
        meta = json.loads(header.get("json", "{}"))
    except (SafetensorError, OSError, ValueError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from None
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
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{info_path}: not valid JSON ({exc})") from None
    if info.get("format") != MODEL_FORMAT:
        raise CheckpointError(
            f"{info_path}: field 'format' is {info.get('format')!r}, expected {MODEL_FORMAT!r}"
        )
    tensors, _ = load_tensors(path)
    return tensors, info
