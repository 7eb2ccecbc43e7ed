"""The root causes the reader fuzzing of issue 18 found, one test each: every damaged input
ends in the reader's own error, naming the file and the field or line, quickly and without
allocating what the file merely claims."""

from __future__ import annotations

import functools
import io
import json
import math
import pickle
import struct
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file, save_file

from bench.fuzz import _tiny_models, cache_seeds, model_seeds, training_state_seeds
from core import schema
from core.checkpoint import (
    CheckpointError,
    config_weight_bound,
    load_model_files,
    load_training_state,
    read_metrics,
    read_run_json,
)
from core.data.amass import AMASSError, read_amass_npz
from core.data.bvh import BVHError, load_bvh, parse_bvh_text
from core.data.cache import CacheError
from core.data.dataset import load_cache
from core.data.gta import GTAError, read_gta_sample
from core.data.humanact12 import ActionPickleError, read_action_pickle
from core.data.ntu import NTUError, parse_skeleton_text
from core.motion import Motion, MotionFileError
from core.sampling import MotionSampler, SamplingError
from core.skeleton import NTU25

model_seeds = functools.cache(functools.partial(model_seeds, ("actformer",)))  # built once
cache_seeds = functools.cache(cache_seeds)
training_state_seeds = functools.cache(training_state_seeds)


def _write(folder: Path, seed: dict[str, bytes]) -> Path:
    for name, data in seed.items():
        (folder / name).write_bytes(data)
    return folder / next(iter(seed))


def _peak_mib(fn) -> float:
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak / 2**20


# --- motion .npz --------------------------------------------------------------------------


@pytest.fixture
def motion_file(tmp_path) -> Path:
    joints = np.random.default_rng(0).normal(size=(1, 4, 25, 3)).astype(np.float32)
    path = tmp_path / "m.npz"
    Motion(joints, NTU25, 30.0, "walk", 3).save_npz(path)
    return path


def test_a_flipped_byte_in_a_member_is_a_motion_file_error(motion_file):
    data = bytearray(motion_file.read_bytes())
    with zipfile.ZipFile(motion_file) as zf:
        info = zf.getinfo("joints.npy")
    data[info.header_offset + 30 + len(info.filename) + 200] ^= 0x10  # inside the array data
    motion_file.write_bytes(bytes(data))
    with pytest.raises(MotionFileError, match=r"m\.npz: .*Bad CRC-32"):
        Motion.load_npz(motion_file)


def _replace_member(path: Path, name: str, raw: bytes, compress=zipfile.ZIP_STORED) -> None:
    with zipfile.ZipFile(path) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist()}
    members[name] = raw
    with zipfile.ZipFile(path, "w", compression=compress) as zf:
        for k, v in members.items():
            zf.writestr(k, v)


def _npy(array) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _forged_npy(shape, data: bytes) -> bytes:
    header = repr({"descr": "<f4", "fortran_order": False, "shape": shape}).ljust(117) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + data


def test_a_forged_shape_is_refused_before_allocating(motion_file):
    _replace_member(motion_file, "joints.npy", _forged_npy((10**6, 10**6, 25, 3), bytes(1200)))

    def load():
        with pytest.raises(MotionFileError, match="field 'joints': the header promises"):
            Motion.load_npz(motion_file)

    assert _peak_mib(load) < 20


def test_a_zip_bomb_member_is_refused(motion_file):
    bomb = _forged_npy((1, 10**5, 25, 3), bytes(10**7))
    _replace_member(motion_file, "joints.npy", bomb, zipfile.ZIP_DEFLATED)
    with pytest.raises(MotionFileError, match="field 'joints': compressed member would expand"):
        Motion.load_npz(motion_file)


@pytest.mark.parametrize(
    ("member", "value", "phrase"),
    [
        ("joints", np.full((1, 2, 25, 3), np.nan, np.float32), "field 'joints': expected finite"),
        ("joints", np.full((1, 2, 25, 3), 1e300), "field 'joints': expected finite"),
        ("fps", np.float64(np.inf), "field 'fps': expected a number"),
        ("fps", np.array("30"), "field 'fps': expected one number"),
        ("parents", np.array([-1.5]), "field 'parents': expected a list of integers"),
        ("joints", np.array([object()], dtype=object), "field 'joints': dtype object"),
    ],
)
def test_bad_motion_fields_are_named(motion_file, member, value, phrase):
    if value.dtype == object:
        raw = _npy(np.zeros(1)).replace(b"'<f8'", b"'|O' ")
    else:
        raw = _npy(value)
    _replace_member(motion_file, f"{member}.npy", raw)
    with pytest.raises(MotionFileError, match=phrase) as err:
        Motion.load_npz(motion_file)
    assert str(motion_file) in str(err.value)


def test_a_file_that_is_not_a_zip_is_a_motion_file_error(tmp_path):
    path = tmp_path / "plain.npz"
    path.write_bytes(_npy(np.zeros(3)))  # an .npy, not an archive
    with pytest.raises(MotionFileError, match="plain.npz: not a readable motion file"):
        Motion.load_npz(path)


# --- JSON ---------------------------------------------------------------------------------


def test_deep_json_is_refused_everywhere(tmp_path):
    deep = "[" * 1000 + "]" * 1000
    model = _write(tmp_path, model_seeds()[0])
    info = json.loads(model.read_text())
    model.write_text(json.dumps(info)[:-1] + ', "deep": ' + deep + "}")
    with pytest.raises(CheckpointError, match="model.json: JSON nested deeper than 64"):
        load_model_files(model)

    state = _write(tmp_path, training_state_seeds()[0])
    tensors = load_file(str(state))
    save_file(tensors, str(state), metadata={"json": deep})
    with pytest.raises(CheckpointError, match=r"training_state.safetensors \(header metadata\)"):
        load_training_state(state)

    cache = tmp_path / "cache"
    cache.mkdir()
    manifest = _write(cache, cache_seeds()[0])
    manifest.write_text(manifest.read_text()[:-1] + ', "deep": ' + deep + "}")
    with pytest.raises(CacheError, match="manifest.json: JSON nested deeper than 64"):
        load_cache(cache)


def test_json_numbers_that_overflow_are_refused():
    with pytest.raises(schema.SchemaError, match="x.json: not valid JSON.*finite float"):
        schema.parse_json('{"fps": 1e999}', "x.json")
    assert schema.json_depth('{"a": "[[[\\"[["}') == 1


def test_a_schema_error_names_the_file_and_the_field_path():
    spec = schema.Object({"generator": schema.Field(schema.Object({
        "depth": schema.Field(schema.Int(0, 64))}))})  # fmt: skip
    with pytest.raises(schema.SchemaError) as err:
        schema.check({"generator": {"depth": 2**31}}, spec, "model.json")
    assert str(err.value) == (
        "model.json: field 'generator.depth' must be an integer in 0..64, got 2147483648"
    )
    with pytest.raises(schema.SchemaError, match="field 'generator' must be an object, got "
                       "nothing"):  # fmt: skip
        schema.check({}, spec, "model.json")


# --- model files and training state -----------------------------------------------------


def test_depth_two_to_the_31_is_refused_at_once(tmp_path):
    model = _write(tmp_path, model_seeds()[0])
    info = json.loads(model.read_text())
    info["generator"]["depth"] = 2**31
    model.write_text(json.dumps(info))
    start = time.perf_counter()
    with pytest.raises(CheckpointError, match="model.json: field 'generator.depth' must be"):
        MotionSampler.load(model)
    assert time.perf_counter() - start < 5


def test_a_config_larger_than_its_weights_is_refused_before_building(tmp_path):
    model = _write(tmp_path, model_seeds()[0])
    info = json.loads(model.read_text())
    info["generator"].update(width=4096, depth=64, heads=64, frames=4096)  # ~10^10 weights
    model.write_text(json.dumps(info))
    start = time.perf_counter()
    with pytest.raises(CheckpointError, match="the model config needs at least"):
        MotionSampler.load(model)
    assert time.perf_counter() - start < 5


def test_nan_weights_are_refused_in_a_training_state(tmp_path):
    state = _write(tmp_path, training_state_seeds()[0])
    tensors = load_file(str(state))
    with open(state, "rb") as f:
        n = int.from_bytes(f.read(8), "little")
        meta = json.loads(f.read(n))["__metadata__"]
    key = next(k for k, v in tensors.items() if v.is_floating_point() and v.numel())
    tensors[key] = tensors[key].clone()
    tensors[key].view(-1)[0] = float("nan")
    save_file(tensors, str(state), metadata=meta)
    with pytest.raises(CheckpointError, match=f"tensor '{key}' holds NaN"):
        load_training_state(state)


def test_a_layout_naming_a_missing_tensor_is_refused(tmp_path):
    state = _write(tmp_path, training_state_seeds()[0])
    tensors = load_file(str(state))
    save_file(
        tensors,
        str(state),
        metadata={"json": json.dumps({"iteration": 1, "layout": {"g": {"__tensor__": "nope"}}})},
    )
    with pytest.raises(CheckpointError, match="layout names tensor 'nope'"):
        load_training_state(state)
    save_file(tensors, str(state), metadata={"json": json.dumps({"iteration": -1, "layout": {}})})
    with pytest.raises(CheckpointError, match="field 'iteration' must be an integer"):
        load_training_state(state)


# --- cache --------------------------------------------------------------------------------


@pytest.fixture
def cache(tmp_path) -> Path:
    folder = tmp_path / "cache"
    folder.mkdir()
    _write(folder, cache_seeds()[0])
    return folder


def _edit_split(folder: Path, key: str, change) -> None:
    path = folder / "train.npz"
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays[key] = change(arrays[key])
    np.savez(path, **arrays)


def test_negative_cache_labels_are_refused(cache):
    _edit_split(cache, "labels", lambda a: np.where(np.arange(a.size) == 1, -2, a))
    with pytest.raises(CacheError, match=r"train\.npz: field 'labels': expected class indices "
                       r"in 0\.\.1, found -2"):  # fmt: skip
        load_cache(cache)


@pytest.mark.parametrize(
    ("change", "phrase"),
    [
        (lambda m: m.update(persons="1"), "field 'persons' must be an integer"),
        (lambda m: m.pop("classes"), "field 'classes' must be a list"),
        (lambda m: m.update(fps=float("nan")), "non-finite number NaN"),
        (lambda m: m["splits"]["train"].update(file="../x.npz"), "'splits.train.file' must be"),
        (lambda m: m.update(vertices=24), "fields 'vertices', 'channels' must be"),
        (lambda m: m["skeleton"].update(parents=[-1] * 25), "field 'skeleton'"),
    ],
)
def test_bad_manifest_fields_are_named(cache, change, phrase):
    path = cache / "manifest.json"
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))
    with pytest.raises(CacheError, match=phrase) as err:
        load_cache(cache)
    assert "manifest.json" in str(err.value)


def test_cache_offsets_and_non_finite_data_are_refused(cache):
    _edit_split(cache, "offsets", lambda a: a[::-1].copy())
    with pytest.raises(CacheError, match="field 'offsets'"):
        load_cache(cache)
    _write(cache, cache_seeds()[0])
    _edit_split(cache, "data", lambda a: np.where(a == a.flat[0], np.inf, a).astype(np.float32))
    with pytest.raises(CacheError, match="field 'data': NaN or infinite"):
        load_cache(cache)


# --- BVH ----------------------------------------------------------------------------------


def _rig(joints: int, root_channels: str = "CHANNELS 3 Xposition Yposition Zposition") -> str:
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", root_channels]
    for i in range(1, joints):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 0"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * joints
    return "\n".join(lines) + "\n"


def test_zero_channels_and_thirty_million_frames_allocate_nothing(tmp_path):
    path = tmp_path / "tiny.bvh"
    path.write_text(_rig(60, "CHANNELS 0") + "MOTION\nFrames: 30000000\nFrame Time: 0.033\n")
    assert path.stat().st_size < 3000

    def load():
        with pytest.raises(BVHError, match=r"tiny\.bvh: line \d+: expected at most 4194304 "
                           "frames × nodes"):  # fmt: skip
            load_bvh(path)

    assert _peak_mib(load) < 20


@pytest.mark.parametrize("frame_time", ["5e-324", "0", "1e-300", "1e300", "nan"])
def test_frame_times_that_overflow_the_rate_are_refused(frame_time):
    text = _rig(3) + f"MOTION\nFrames: 1\nFrame Time: {frame_time}\n0 0 0\n"
    with pytest.raises(BVHError, match="x.bvh: line 23: expected a positive frame time"):
        parse_bvh_text(text, "x.bvh")


def test_loading_is_linear_in_the_joint_count(tmp_path):
    def seconds(joints: int) -> float:
        path = tmp_path / f"r{joints}.bvh"
        path.write_text(_rig(joints) + "MOTION\nFrames: 2\nFrame Time: 0.033\n0 0 0\n0 0 1\n")
        best = math.inf
        for _ in range(2):
            start = time.perf_counter()
            motion = load_bvh(path, unit_scale=0.01)
            best = min(best, time.perf_counter() - start)
        assert motion.joints.shape == (1, 2, joints, 3)
        return best

    small, large = seconds(2000), seconds(8000)
    assert large < 8 * small + 0.5, (small, large)  # quadratic would be 16×


# --- NTU, AMASS, GTA ----------------------------------------------------------------------


def test_many_ntu_body_ids_are_refused_before_the_tracks_are_allocated():
    joint = "0.1 0.2 3 250 200 960 540 0.9 0.1 0.2 0.3 2"
    frames = 2000
    lines = [str(frames)]
    for f in range(frames):
        lines += ["1", f"{f} 0 1 2 1 2 0 0.01 -0.02 2", "25"] + [joint] * 25
    with pytest.raises(NTUError, match="2000 body IDs over 2000 frames"):
        parse_skeleton_text("\n".join(lines) + "\n", "x.skeleton")


def test_amass_and_gta_rates_must_be_finite(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, poses=np.zeros((3, 156)), trans=np.zeros((3, 3)), mocap_framerate=np.inf)
    with pytest.raises(AMASSError, match="a.npz: field 'mocap_framerate' is inf"):
        read_amass_npz(path)
    path = tmp_path / "g.npz"
    np.savez(path, joints=np.zeros((1, 3, 22, 3)), label=np.array("walk"), fps=np.inf)
    with pytest.raises(GTAError, match="g.npz: fps is inf"):
        read_gta_sample(path)
    np.savez(path, joints=np.zeros((1, 3, 22, 3)), label=np.array([1, 2]))
    with pytest.raises(GTAError, match="g.npz: expected numeric joints and one label"):
        read_gta_sample(path)


def test_the_weight_bound_never_refuses_the_seed_models():
    for _, model, info in _tiny_models():
        held = sum(t.numel() for t in model.state_dict().values())
        config = next(v for k, v in info.items() if k in ("generator", "model_config"))
        assert config_weight_bound(config) <= held


# --- run folders, pickles, sampling -------------------------------------------------------


def test_metrics_lines_torn_last_line_dropped_other_bad_lines_named(tmp_path):
    log = tmp_path / "metrics.jsonl"
    log.write_text('{"iteration": 1, "loss": NaN}\n{"iteration": 2}\n{"itera')
    rows, dropped = read_metrics(tmp_path)
    assert [r["iteration"] for r in rows] == [1, 2] and dropped
    log.write_text('{"iteration": 1}\n' + "[" * 1000 + "]" * 1000 + '\n{"iteration": 3}\n')
    with pytest.raises(CheckpointError, match=r"metrics\.jsonl:2: JSON nested deeper"):
        read_metrics(log)
    log.write_text('{"iteration": "1"}\n{"iteration": 2}\n')
    with pytest.raises(CheckpointError, match=r"metrics\.jsonl:1: field 'iteration' must be"):
        read_metrics(log)


def test_run_json_fields_are_checked(tmp_path):
    _, _, info = _tiny_models(("actformer",))[0]
    (tmp_path / "run.json").write_text(json.dumps({**info, "persons": 1}))
    assert read_run_json(tmp_path)["persons"] == 1
    (tmp_path / "run.json").write_text(json.dumps({**info, "persons": 0}))
    with pytest.raises(CheckpointError, match=r"run\.json: field 'persons' must be an integer"):
        read_run_json(tmp_path)


def test_pickled_lists_that_share_references_are_refused(tmp_path):
    shared = [[0.0] * 72] * 10  # a pickle stores this once and refers to it: nested lists
    data = {"poses": [shared] * 3, "joints3D": [np.zeros((10, 24, 3))] * 3, "y": [0, 1, 2]}
    path = tmp_path / "h.pkl"
    path.write_bytes(pickle.dumps(data))
    with pytest.raises(ActionPickleError, match="'poses' holds entries that are not numeric"):
        read_action_pickle(path, trust_pickle=True)


def test_weights_that_overflow_give_a_sampling_error(tmp_path):
    model = _write(tmp_path, model_seeds()[0])
    tensors = load_file(str(model.with_suffix(".safetensors")))
    huge = {k: (v * 1e30 if v.is_floating_point() else v) for k, v in tensors.items()}
    save_file(huge, str(model.with_suffix(".safetensors")), metadata={"format": "x"})
    sampler = MotionSampler.load(model)
    with pytest.raises(SamplingError, match="produced NaN or infinite joints"):
        sampler.sample(0, seed=1)


def test_an_unterminated_npy_header_is_a_motion_file_error(motion_file):
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (3,".ljust(117) + "\n"
    raw = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + bytes(12)
    _replace_member(motion_file, "joints.npy", raw)  # numpy's tokenizer raises TokenError
    with pytest.raises(MotionFileError, match=r"m\.npz: not a readable motion file.*TokenError"):
        Motion.load_npz(motion_file)


class _HugeArray:
    def __reduce__(self):
        return np._core.multiarray._reconstruct, (np.ndarray, (10**12,), b"b")


def test_a_pickle_cannot_ask_numpy_for_a_huge_array(tmp_path):
    path = tmp_path / "h.pkl"
    path.write_bytes(pickle.dumps({"poses": [_HugeArray()], "joints3D": [], "y": []}))
    with pytest.raises(ActionPickleError, match=r"h\.pkl: .*shape \(1000000000000,\) is larger"):
        read_action_pickle(path, trust_pickle=True)


def test_a_pickle_memo_index_larger_than_the_file_is_refused(tmp_path):
    path = tmp_path / "h.pkl"
    path.write_bytes(b"\x80\x04K\x01r" + struct.pack("<I", 2**31) + b".")  # LONG_BINPUT 2^31
    with pytest.raises(ActionPickleError, match=r"h\.pkl: memo index 2147483648 is larger"):
        read_action_pickle(path, trust_pickle=True)
