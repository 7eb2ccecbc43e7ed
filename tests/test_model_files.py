"""Model files that are malformed in the ways fuzzing found: each gets `CheckpointError`
naming the file and the field, never another exception, a hang or NaN weights."""

from __future__ import annotations

import json
import shutil

import pytest
from safetensors.torch import load_file, save_file

from core.checkpoint import CheckpointError, load_model_files, parse_json
from core.sampling import DEFAULT_MODELS


@pytest.fixture
def model(tmp_path):
    source = DEFAULT_MODELS[1]
    target = tmp_path / "m.safetensors"
    shutil.copy(source, target)
    shutil.copy(source.with_suffix(".json"), target.with_suffix(".json"))
    return target


def _edit(model, change) -> None:
    path = model.with_suffix(".json")
    info = json.loads(path.read_text())
    change(info)
    path.write_text(json.dumps(info))


def test_the_copied_model_loads(model):
    tensors, info = load_model_files(model)
    assert tensors and info["class_names"]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda i: i.update(class_names="walk"), "'class_names' must be a non-empty list"),
        (lambda i: i.update(fps=-3), "'fps' must be a number in"),
        (lambda i: i.update(fps=True), "'fps' must be a number in"),
        (lambda i: i.update(bone_lengths=[0.1, "x"]), r"'bone_lengths\[1\]' must be a number"),
        (lambda i: i.update(skeleton=[1]), "'skeleton' must be an object"),
        (lambda i: i.update(generator=None), "'generator' must be an object"),
        (lambda i: i["generator"].update(depth=2**31), "'generator.depth' must be an integer"),
        (lambda i: i["generator"].update(width=-1), "'generator.width' must be an integer"),
    ],
)
def test_bad_fields_are_named(model, change, message):
    _edit(model, change)
    with pytest.raises(CheckpointError, match=message) as err:
        load_model_files(model)
    assert "m.json" in str(err.value)


def test_deep_nesting_nan_literals_and_other_json_are_refused(model):
    path = model.with_suffix(".json")
    info = json.loads(path.read_text())
    path.write_text(
        json.dumps({**info, "extra": {"x": [[[[[[[[[]]]]]]]]]}})[:-1]
        + ', "d":'
        + "[" * 5000
        + "]" * 5000
        + "}"
    )
    with pytest.raises(CheckpointError, match="nested deeper than 64"):
        load_model_files(model)
    path.write_text(json.dumps(info).replace('"fps": 30.0', '"fps": NaN'))
    with pytest.raises(CheckpointError, match="non-finite number NaN"):
        load_model_files(model)
    path.write_text("[1, 2]")
    with pytest.raises(CheckpointError, match="expected a JSON object"):
        load_model_files(model)
    path.write_bytes(b"\xff\xfe{")
    with pytest.raises(CheckpointError, match="cannot read the model description"):
        load_model_files(model)


def test_non_finite_weights_are_refused(model):
    tensors = load_file(str(model))
    key = next(k for k, v in tensors.items() if v.is_floating_point())
    tensors[key] = tensors[key].clone()
    tensors[key].view(-1)[0] = float("nan")
    save_file(tensors, str(model), metadata={"json": json.dumps({"format": "x"})})
    with pytest.raises(CheckpointError, match=f"tensor '{key}' holds NaN"):
        load_model_files(model)


def test_parse_json_ignores_brackets_inside_strings():
    text = json.dumps({"a": "[" * 200, "b": '\\"{{{'})
    assert parse_json(text, "x.json") == {"a": "[" * 200, "b": '\\"{{{'}
