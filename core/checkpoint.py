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

from core import schema
from core.atomic import atomic_path, write_text_atomic
from core.input_checks import ModelPathError, model_file_path

MODEL_FORMAT = "actformer-lab/generator"
MODEL_FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or not what the caller expected."""


MAX_JSON_DEPTH = schema.MAX_JSON_DEPTH
MAX_HEADER_BYTES = 100 << 20  # a safetensors header (tensor table + metadata) is never larger


def one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's text on one line (torch's state-dict errors span several)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_json(text: str, where: str) -> object:
    """`core.schema.parse_json` raising `CheckpointError`: nesting deeper than
    `MAX_JSON_DEPTH`, NaN / Infinity literals, floats that overflow and malformed text."""
    return schema.parse_json(text, where, CheckpointError)


def save_tensors(path: str | os.PathLike, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    """Write ``tensors`` with ``meta`` (JSON) in the safetensors header, atomically."""
    tensors = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={"json": json.dumps(meta)})


def load_tensors(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], dict]:
    """The file's tensors and its ``meta`` (`save_tensors`), checked."""
    meta = load_meta(path)
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError, OverflowError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from None
    return tensors, meta


def load_meta(path: str | os.PathLike) -> dict:
    """The ``meta`` that `save_tensors` wrote, without reading the tensors."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    _check_header(path)
    try:
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            header = f.metadata() or {}
    except (SafetensorError, OSError, ValueError, OverflowError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from None
    meta = parse_json(header.get("json", "{}"), f"{path} (header metadata)")
    if not isinstance(meta, dict):
        raise CheckpointError(
            f"{path}: header metadata is {type(meta).__name__}, expected an object"
        )
    return meta


def _check_header(path: Path) -> None:
    """The safetensors header (an 8-byte length, then JSON) fits the file and is JSON of
    bounded depth, before safetensors reads it."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(8)
            length = int.from_bytes(head, "little") if len(head) == 8 else -1
            if not 0 < length <= min(size - 8, MAX_HEADER_BYTES):
                raise CheckpointError(f"{path}: not a safetensors file (header length "
                                      f"{length}, file of {size} bytes)")  # fmt: skip
            text = f.read(length).decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from None
    header = parse_json(text, f"{path} (safetensors header)")
    if not isinstance(header, dict):
        raise CheckpointError(f"{path}: safetensors header is not an object")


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


def unflatten_state(tensors: dict[str, torch.Tensor], layout, where: str = "training state"):
    """Inverse of `flatten_state`; a layout that names a tensor the file lacks or is not
    of that shape raises `CheckpointError` naming ``where``."""
    if isinstance(layout, dict) and "__tensor__" in layout:
        key = layout["__tensor__"]
        if not isinstance(key, str) or key not in tensors:
            raise CheckpointError(f"{where}: the layout names tensor {key!r}, not in the file")
        return tensors[key]
    if isinstance(layout, dict) and "__dict__" in layout:
        items = layout["__dict__"]
        if not isinstance(items, list) or not all(
            isinstance(i, list) and len(i) == 2 and isinstance(i[0], str | int) for i in items
        ):
            raise CheckpointError(f"{where}: a '__dict__' of the layout is not a list of "
                                  "[key, value] pairs")  # fmt: skip
        return {k: unflatten_state(tensors, v, where) for k, v in items}
    if isinstance(layout, list):
        return [unflatten_state(tensors, v, where) for v in layout]
    return layout


TRAINING_STATE_SPEC = schema.Object({
    "iteration": schema.Field(schema.Int(0, 1 << 62)),
    "layout": schema.Field(schema.Map(schema.AnyJSON(), max_keys=64)),
    "run": schema.Field(schema.Object({"model": schema.Field(schema.Str(64), False)}), False),
})  # fmt: skip


def load_training_state(path: str | os.PathLike) -> tuple[dict, dict]:
    """A training state's parts (``layout`` unflattened) and its metadata, checked:
    `TRAINING_STATE_SPEC`, every tensor the layout names present, floating tensors finite."""
    tensors, meta = load_tensors(path)
    schema.check(meta, TRAINING_STATE_SPEC, f"{path} (header metadata)", CheckpointError)
    for key, tensor in tensors.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise CheckpointError(f"{path}: tensor {key!r} holds NaN or infinite values")
    state = {k: unflatten_state(tensors, v, str(path)) for k, v in meta["layout"].items()}
    return state, meta


def save_model(path: str | os.PathLike, generator: torch.nn.Module, info: dict) -> None:
    """Write ``PATH.safetensors`` (weights) and ``PATH.json`` (``info`` + format tag)."""
    path = Path(path).with_suffix(".safetensors")
    meta = {"format": MODEL_FORMAT, "version": MODEL_FORMAT_VERSION, **info}
    save_tensors(path, generator.state_dict(), {"format": MODEL_FORMAT})
    write_text_atomic(path.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")


def load_model_files(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a model written by `save_model` (path to the .safetensors, the .json or a run dir)."""
    try:
        path = model_file_path(path)
    except ModelPathError as exc:
        raise CheckpointError(str(exc)) from None
    if not path.is_file():
        raise CheckpointError(f"{path}: model file not found")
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


# Bounds of a model config's fields by name (other integers: 0..MAX_GENERATOR_SIZE). A
# model within them can still be large: `core.sampling` compares its shapes with the weights
# file before allocating it.
MAX_GENERATOR_SIZE = 1 << 16
CONFIG_INT_LIMITS = {
    "num_classes": (1, 100_000), "vertices": (1, 1000), "channels": (1, 16),
    "persons": (1, 64), "frames": (1, 4096), "latent_channels": (1, 4096), "width": (0, 4096),
    "depth": (0, 64), "layers": (0, 64), "heads": (1, 64), "hidden": (1, 8192),
    "latent": (1, 4096), "feedforward": (1, 16384), "prior_layers": (0, 64),
    "posterior_layers": (0, 64), "decoder_layers": (0, 64), "kernel": (1, 63),
    "batch_size": (1, 1 << 20), "iterations": (0, 1 << 40), "d_steps": (1, 100),
}  # fmt: skip
_CONFIG_VALUE = schema.OneOf((
    schema.Int(0, MAX_GENERATOR_SIZE), schema.Number(), schema.Bool(), schema.Str(64),
    schema.Null(), schema.List(schema.Int(0, MAX_GENERATOR_SIZE), 0, 64),
))  # fmt: skip


def _config_spec() -> schema.Object:
    fields = {
        k: schema.Field(schema.Int(lo, hi), False) for k, (lo, hi) in CONFIG_INT_LIMITS.items()
    }
    fields["widths"] = schema.Field(schema.List(schema.Int(1, 4096), 1, 16), False)
    fields["edges"] = schema.Field(
        schema.List(schema.List(schema.Int(0, 999), 2, 2), 0, 10_000), False
    )
    return schema.Object(fields, extra=_CONFIG_VALUE, max_keys=256)


SKELETON_SPEC = schema.Object({
    "name": schema.Field(schema.Str(256, nonempty=True)),
    "joint_names": schema.Field(schema.List(schema.Str(256, nonempty=True), 1, 10_000)),
    "parents": schema.Field(schema.List(schema.Int(-1, 9_999), 1, 10_000)),
    "left_joints": schema.Field(schema.List(schema.Int(0, 9_999), 0, 10_000), False),
    "right_joints": schema.Field(schema.List(schema.Int(0, 9_999), 0, 10_000), False),
})  # fmt: skip
_POSITION = schema.List(schema.Number(-1e4, 1e4), 3, 3)


def model_description_spec(section: str) -> schema.Object:
    """The fields a sampler reads (``section``: where the kind keeps its config)."""
    return schema.Object({
        "class_names": schema.Field(schema.List(schema.Str(1024, nonempty=True), 1, 100_000,
                                                what="a non-empty list of names")),
        "fps": schema.Field(schema.Number(0, 10_000, open_lo=True)),
        "bone_lengths": schema.Field(schema.List(schema.Number(0, 1e6), 1, 10_000,
                                                 what="a list of finite lengths ≥ 0")),
        "skeleton": schema.Field(SKELETON_SPEC),
        "model": schema.Field(schema.Str(64, nonempty=True), False),
        section: schema.Field(_config_spec()),
        "dataset": schema.Field(schema.Str(1024), False),
        "persons": schema.Field(schema.Int(1, 64), False),
        "iteration": schema.Field(schema.Int(0, 1 << 62), False),
        "extra": schema.Field(schema.optional(schema.Object({
            "rest_joints": schema.Field(schema.optional(schema.List(_POSITION, 1, 10_000)), False),
        })), False),
        "training": schema.Field(schema.optional(schema.Object({
            "single_length_scale": schema.Field(
                schema.optional(schema.Number(0, 1e6, open_lo=True)), False),
            "prior": schema.Field(schema.Str(16, choices=("gp", "gaussian")), False),
        })), False),
    })  # fmt: skip


def check_model_description(info: dict, where: str) -> None:
    """The fields a sampler reads, with their types and ranges (`model_description_spec`),
    or `CheckpointError` naming ``where`` and the field."""
    model = info.get("model", "actformer") if isinstance(info, dict) else None
    if not isinstance(model, str) or not model:
        schema.check(model, schema.Str(64, nonempty=True), where, CheckpointError, "model")
    # ActFormer files keep their config under "generator", the other kinds under "model_config"
    section = "generator" if model == "actformer" else "model_config"
    schema.check(info, model_description_spec(section), where, CheckpointError)


_WIDTHS = ("width", "hidden")
_DEPTHS = ("depth", "layers", "prior_layers", "posterior_layers", "decoder_layers")


def config_weight_bound(config: dict) -> int:
    """A lower bound on the weights a model config builds (every kind has, per block, at
    least one width × width map, a width × feed-forward map and consecutive graph widths,
    and a class embedding of at least ``num_classes × width``)."""

    def num(key: str, default: int = 0) -> int:
        value = config.get(key, default)
        return value if isinstance(value, int) and not isinstance(value, bool) else default

    width = max(num(k) for k in _WIDTHS)
    if "width" in config and num("width") == 0:  # ActFormer: 0 → 8 × vertices
        width = max(width, 8 * num("vertices", 25))
    depth = max(num(k) for k in _DEPTHS)
    widths = [w for w in config.get("widths") or () if isinstance(w, int)]
    bound = width * width * depth + num("feedforward") * width * depth
    bound += sum(a * b for a, b in zip(widths, widths[1:], strict=False))
    return bound + num("num_classes") * max(width, *widths, 1)


def check_config_fits(config: dict, tensors: dict[str, torch.Tensor], where: str) -> None:
    """`CheckpointError` when ``config`` would build more weights than the file holds
    (`config_weight_bound`): checked before the model is allocated."""
    held = sum(t.numel() for t in tensors.values())
    need = config_weight_bound(config)
    if need > held:
        raise CheckpointError(f"{where}: the model config needs at least {need} weights, the "
                              f"file holds {held}")  # fmt: skip


# --- run folders ------------------------------------------------------------------------


def read_run_json(folder: str | os.PathLike) -> dict:
    """A run folder's ``run.json`` (the model description's fields, plus ``persons``),
    checked like a model description; `CheckpointError` names the file and the field."""
    path = Path(folder) / "run.json"
    info = schema.read_json_file(path, CheckpointError, what="run description")
    if not isinstance(info, dict):
        raise CheckpointError(f"{path}: expected a JSON object, got {type(info).__name__}")
    check_model_description(info, str(path))
    extra = schema.Object({
        "persons": schema.Field(schema.Int(1, 64)),
        "discriminator": schema.Field(schema.Map(schema.AnyJSON(), max_keys=256), False),
    })  # fmt: skip
    return schema.check(info, extra, str(path), CheckpointError)


METRICS_LINE_SPEC = schema.Object({"iteration": schema.Field(schema.Int(0, 1 << 62))})


def read_metrics(path: str | os.PathLike, max_bytes: int = 1 << 30) -> tuple[list[dict], bool]:
    """The rows of a ``metrics.jsonl`` (a run folder or the file) and whether a torn last
    line was dropped. Rows are objects with an ``iteration``; losses may be NaN (a diverged
    run logs them). Any other damaged line raises `CheckpointError` naming file and line."""
    path = Path(path)
    if path.is_dir():
        path = path / "metrics.jsonl"
    try:
        if path.stat().st_size > max_bytes:
            raise CheckpointError(f"{path}: a log of more than {max_bytes} bytes")
        text = path.read_bytes().decode("utf-8", errors="replace")
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read the training log ({exc})") from None
    lines = [(n, line) for n, line in enumerate(text.split("\n"), start=1) if line.strip()]
    rows: list[dict] = []
    for k, (n, line) in enumerate(lines):
        try:
            row = schema.parse_json(line, f"{path}:{n}", CheckpointError, allow_nan=True)
            rows.append(schema.check(row, METRICS_LINE_SPEC, f"{path}:{n}", CheckpointError))
        except CheckpointError:
            if k == len(lines) - 1 and not text.endswith("\n"):  # torn by a crash mid-write
                return rows, True
            raise
    return rows, False
