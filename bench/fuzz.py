"""Fuzzing the project's readers: ``python -m bench.fuzz FORMAT --n N [--seed S] [--out F]``.

Valid seed files are made in code with the project's own writers (and, for BVH, cut from the
files under ``../shared/data`` when they are there), mutated (truncations, byte flips, token
edits, huge and non-finite numbers, deep nesting, other encodings, forged headers), and fed
to the format's reader in a worker process. Each input ends in one class:

* ``accepted``: the reader returned a valid object (finite values);
* ``refused``: the reader raised the format's own error class;
* ``crash``: any other exception, or the worker died;
* ``blowup``: the worker ran out of its address-space limit (``RLIMIT_AS`` = its size after
  start-up + ``--memory-gib``, 2 GiB by default): a ``MemoryError`` or an allocator failure;
* ``hang``: no answer within ``--timeout`` seconds (the worker is killed and restarted);
* ``nonfinite``: accepted, but NaN or infinite values (joints, fps, weights) got through.

The report (JSON, on stdout or ``--out``) counts the classes per format and keeps a few
example messages of each. Formats: bvh, ntu, npz, model, cache, training-state, amass, gta,
babel, or all. Not part of CI; `tests/test_fuzz_readers.py` runs a short seeded campaign.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import resource
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
import zipfile
from collections import Counter
from pathlib import Path

FORMATS = (
    "bvh", "ntu", "npz", "model", "cache", "training-state", "run", "amass", "gta", "babel",
    "humanact12",
)  # fmt: skip
CLASSES = ("accepted", "refused", "crash", "blowup", "hang", "nonfinite")
SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"

# Mutated files are cut to this size: readers hold a file in memory, and a file larger than
# the memory limit would count as a blow-up of the harness, not of the reader.
MAX_INPUT_BYTES = 64 << 20

# A seed: file name → bytes; the first file is the one the reader is given.
Seed = dict[str, bytes]

# --- seeds ----------------------------------------------------------------------------------


def _bvh_text(joints: int, frames: int, channels_root: int = 6, rot: str = "ZXY") -> str:
    lines = ["HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0"]
    names = ["Xposition", "Yposition", "Zposition"][: max(channels_root - 3, 0)]
    names += [f"{a}rotation" for a in rot][: min(channels_root, 3)]
    lines.append(f"  CHANNELS {len(names)} {' '.join(names)}")
    total = len(names)
    for j in range(1, joints):
        lines += [f"  JOINT J{j}", "  {", f"    OFFSET 0 {5 + j % 7} {j % 3}"]
        lines.append(f"    CHANNELS 3 {' '.join(f'{a}rotation' for a in rot)}")
        total += 3
    lines += ["  End Site", "  {", "    OFFSET 0 8 0", "  }"]
    lines += ["  }"] * (joints - 1) + ["}"]
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"]
    rng = random.Random(joints * 31 + frames)
    for _ in range(frames):
        lines.append(" ".join(f"{rng.uniform(-90, 90):.4f}" for _ in range(total)))
    return "\n".join(lines) + "\n"


def _cut_bvh(text: str, frames: int) -> str:
    """A real file's header and first ``frames`` frames."""
    head, _, motion = text.partition("MOTION")
    lines = [ln for ln in motion.splitlines() if ln.strip()]
    data = lines[2 : 2 + frames]
    return f"{head}MOTION\nFrames: {len(data)}\n{lines[1]}\n" + "\n".join(data) + "\n"


def bvh_seeds() -> list[Seed]:
    seeds = [
        {"a.bvh": _bvh_text(5, 4).encode()},
        {"b.bvh": _bvh_text(12, 3, 3, "XYZ").encode()},
        {"c.bvh": _bvh_text(2, 6, 6).encode()},
    ]
    shared = sorted(SHARED_DATA.glob("mocap/**/*.bvh"))[:3]
    for i, path in enumerate(shared):
        seeds.append({f"real{i}.bvh": _cut_bvh(path.read_text("latin-1"), 4).encode()})
    return seeds


def ntu_text(frames: int, bodies: int) -> str:
    """A valid NTU ``.skeleton`` text: ``frames`` frames of ``bodies`` bodies of 25 joints."""
    out = [str(frames)]
    for f in range(frames):
        out.append(str(bodies))
        for b in range(bodies):
            out.append(f"7205759403793{b} 0 1 2 1 2 0 0.01 -0.02 2")
            out.append("25")
            for j in range(25):
                out.append(f"{0.01 * j + b:.4f} {0.04 * j - 0.5:.4f} {3 + 0.01 * f:.4f} "
                           "250.5 200.2 960 540 0.9 0.1 0.2 0.3 2")  # fmt: skip
    return "\n".join(out) + "\n"


def ntu_seeds() -> list[Seed]:
    return [{"S001C001P001R001A001.skeleton": ntu_text(f, b).encode()} for f, b in ((3, 1), (2, 2))]


def _motion_bytes(persons: int, frames: int, builtin: bool) -> bytes:
    import numpy as np

    from core.motion import Motion
    from core.skeleton import NTU25, Skeleton

    skeleton = NTU25 if builtin else Skeleton("rig", ("root", "a", "b"), (-1, 0, 1))
    rng = np.random.default_rng(persons * 10 + frames)
    joints = rng.normal(size=(persons, frames, skeleton.num_joints, 3)).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.npz"
        Motion(joints, skeleton, 30.0, "walk", 7).save_npz(path)
        return path.read_bytes()


def npz_seeds() -> list[Seed]:
    return [{"m.npz": _motion_bytes(1, 4, True)}, {"m.npz": _motion_bytes(2, 3, False)}]


def _tiny_models(kinds: tuple[str, ...] | None = None) -> list[tuple[str, object, dict]]:
    """One small model of each kind (or of ``kinds``) and its description."""
    import numpy as np
    import torch

    from core.models.kinds import KINDS, Body
    from core.skeleton import NTU25, SMPL24

    out = []
    plans = [
        ("actformer", "limbs", dict(latent_channels=8, width=16, depth=1, heads=2, frames=8)),
        ("action2motion", "limbs", dict(hidden=8, latent=4, frames=6)),
        ("actor", "rot6d", dict(width=8, feedforward=16, heads=2, layers=1, frames=6)),
        ("csgn", "limbs", dict(latent_channels=8, widths=(8, 8, 8, 8), frames=8)),
    ]
    for name, rep, hyper in plans:
        if kinds is not None and name not in kinds:
            continue
        kind = KINDS[name]
        skeleton = NTU25 if rep == "limbs" else SMPL24
        sizes = dict(num_classes=3, persons=1)
        sizes["vertices"] = skeleton.num_joints + (rep == "rot6d")
        sizes["channels"] = 3 if rep == "limbs" else 6
        sizes["output" if name == "actformer" else "representation"] = rep
        if name == "csgn":
            sizes["edges"] = [tuple(e) for e in skeleton.bones]
        try:
            cfg = kind.config_class(**sizes, **hyper)
        except (TypeError, ValueError):
            continue  # a kind whose config changed: the other seeds still cover the format
        rest = np.random.default_rng(0).normal(size=(skeleton.num_joints, 3)) * 0.2
        body = Body.of(skeleton, [0.1] * skeleton.num_joints, rest if rep == "rot6d" else None)
        torch.manual_seed(0)
        model = kind.build(cfg, body)
        info = {
            "model": name,
            "class_names": ["walk", "run", "jump"],
            "skeleton": skeleton.to_dict(),
            "fps": 30.0,
            "bone_lengths": [0.1] * skeleton.num_joints,
            kind.config_key: cfg.to_dict(),
            "extra": {"rest_joints": rest.tolist()} if rep == "rot6d" else {},
            "training": {"prior": "gp", "single_length_scale": None},
        }
        out.append((name, model, info))
    return out


def model_seeds(kinds: tuple[str, ...] | None = None) -> list[Seed]:
    from core.checkpoint import save_model

    seeds = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, model, info in _tiny_models(kinds):
            path = Path(tmp) / f"{name}.safetensors"
            save_model(path, model, info)
            seeds.append(
                {
                    "model.json": path.with_suffix(".json").read_bytes(),
                    "model.safetensors": path.read_bytes(),
                }
            )
    return seeds


def training_state_seeds() -> list[Seed]:
    import torch

    from core.checkpoint import flatten_state, save_tensors

    seeds = []
    with tempfile.TemporaryDirectory() as tmp:
        for _name, model, info in _tiny_models(("actformer", "action2motion")):
            opt = torch.optim.Adam(model.parameters(), lr=1e-3)
            for p in model.parameters():
                p.grad = torch.zeros_like(p)
            opt.step()
            parts = {
                "generator": model.state_dict(),
                "g_opt": opt.state_dict(),
                "noise": {"state": torch.Generator().manual_seed(1).get_state()},
            }
            tensors, layout = {}, {}
            for part, state in parts.items():
                flat, layout[part] = flatten_state(part, state)
                tensors.update(flat)
            path = Path(tmp) / "training_state.safetensors"
            save_tensors(path, tensors, {"iteration": 3, "layout": layout, "run": info})
            seeds.append({"training_state.safetensors": path.read_bytes()})
    return seeds


def cache_seeds() -> list[Seed]:
    import numpy as np

    from core.data.cache import CacheWriter
    from core.data.sources import limb_clip
    from core.motion import Motion
    from core.skeleton import NTU25

    seeds = []
    with tempfile.TemporaryDirectory() as tmp:
        for persons in (1, 2):
            out = Path(tmp) / f"cache{persons}"
            rng = np.random.default_rng(persons)
            with CacheWriter(out, dataset="fuzz", name="fuzz", skeleton=NTU25,
                             representation="limbs", persons=persons, fps=30.0) as writer:  # fmt: skip
                for i in range(3):
                    joints = rng.normal(size=(persons, 4 + i, 25, 3)).astype(np.float32)
                    motion = Motion(joints, NTU25, 30.0)
                    writer.add(limb_clip(motion, f"clip{i}", "train", ("a", "b")[i % 2]))
                writer.commit(("a", "b"), source="fuzz")
            seeds.append({"manifest.json": (out / "manifest.json").read_bytes(),
                          "train.npz": (out / "train.npz").read_bytes()})  # fmt: skip
    return seeds


def _npz_bytes(**arrays) -> bytes:
    import io

    import numpy as np

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def amass_seeds() -> list[Seed]:
    import numpy as np

    rng = np.random.default_rng(3)
    return [
        {
            "seq_poses.npz": _npz_bytes(
                poses=rng.normal(size=(6, 156)) * 0.1,
                trans=rng.normal(size=(6, 3)),
                mocap_framerate=np.float64(120.0),
            )
        },  # fmt: skip
        {
            "seq_poses.npz": _npz_bytes(
                poses=rng.normal(size=(4, 72)).astype(np.float32),
                trans=rng.normal(size=(4, 3)).astype(np.float32),
                mocap_frame_rate=np.float32(60.0),
            )
        },  # fmt: skip
    ]


def gta_seeds() -> list[Seed]:
    import numpy as np

    rng = np.random.default_rng(4)
    return [
        {
            "s.npz": _npz_bytes(
                joints=rng.normal(size=(1, 5, 22, 3)), label=np.array("walk"), fps=np.float64(30.0)
            )
        },  # fmt: skip
        {
            "s.npz": _npz_bytes(
                joints3d=rng.normal(size=(5, 22, 3)).astype(np.float32), action=np.int64(2)
            )
        },  # fmt: skip
    ]


def babel_seeds() -> list[Seed]:
    entry = {
        "feat_p": "CMU/01/01_01_poses.npz",
        "dur": 4.0,
        "seq_ann": {"labels": [{"proc_label": "walk", "act_cat": ["walk"]}]},
        "frame_ann": {
            "labels": [{"proc_label": "turn", "act_cat": ["turn"], "start_t": 0.5, "end_t": 1.5}]
        },  # fmt: skip
    }
    return [{"train.json": json.dumps({"1": entry, "2": {**entry, "frame_ann": None}}).encode()}]


def run_seeds() -> list[Seed]:
    _, _, info = _tiny_models(("actformer",))[0]
    rows = [{"iteration": i, "loss_g": 0.5 / i, "loss_d": float("nan") if i == 3 else 1.0}
            for i in range(1, 4)] + [{"iteration": 3, "val_accuracy": 0.5, "val_fid_w": 12.0}]  # fmt: skip
    log = "".join(json.dumps(r) + "\n" for r in rows).encode()
    run = json.dumps({**info, "persons": 1, "dataset": "synthetic"}, indent=2).encode()
    return [{"run.json": run, "metrics.jsonl": log}, {"run.json": run, "metrics.jsonl": log[:-9]}]


def humanact12_seeds() -> list[Seed]:
    import pickle

    import numpy as np

    rng = np.random.default_rng(5)
    seeds = []
    for protocol in (2, 4):
        clips = [
            (rng.normal(size=(t, 72)) * 0.2, rng.normal(size=(t, 24, 3)) * 0.3) for t in (3, 5)
        ]
        data = {"poses": [p for p, _ in clips], "joints3D": [j for _, j in clips], "y": [0, 3]}
        seeds.append({"humanact12poses.pkl": pickle.dumps(data, protocol=protocol)})
    return seeds


SEEDS = {
    "bvh": bvh_seeds,
    "ntu": ntu_seeds,
    "npz": npz_seeds,
    "model": model_seeds,
    "cache": cache_seeds,
    "training-state": training_state_seeds,
    "run": run_seeds,
    "amass": amass_seeds,
    "gta": gta_seeds,
    "babel": babel_seeds,
    "humanact12": humanact12_seeds,
}

# --- mutations ------------------------------------------------------------------------------

NUMBERS = (
    "0", "-1", "-2", "1e309", "-1e309", "nan", "NaN", "inf", "-inf", "Infinity", "5e-324",
    "1e308", "2147483648", "9223372036854775808", "30000000", "1" * 400, "0x10", "1_0", "١",
    "-0", "1e-400", "3.4e38",
)  # fmt: skip
JSON_VALUES = (
    None, True, False, 0, -1, -2, 2**31, 2**63, 1e308, -1e308, 5e-324, "", "x" * 5000, [], {},
    [1, 2], {"a": 1}, [[0] * 3] * 3, "NaN",
)  # fmt: skip


def _text_mutation(data: bytes, rng: random.Random) -> bytes:
    text = data.decode("latin-1")
    choice = rng.randrange(9)
    tokens = text.split(" ") if rng.random() < 0.5 else text.split("\n")
    if choice == 0:  # a number token → an interesting number
        words = text.split()
        idx = [i for i, w in enumerate(words) if any(c.isdigit() for c in w)]
        if idx:
            target = words[rng.choice(idx)]
            return text.replace(target, rng.choice(NUMBERS), rng.choice((1, 1, 1, -1))).encode(
                "latin-1", "replace"
            )
    if choice == 1 and len(tokens) > 1:  # delete a line or word
        del tokens[rng.randrange(len(tokens))]
    elif choice == 2 and tokens:  # duplicate one, many times
        i = rng.randrange(len(tokens))
        tokens[i:i] = [tokens[i]] * rng.choice((1, 2, 50, 2000))
    elif choice == 3 and len(tokens) > 1:  # swap two
        i, j = rng.randrange(len(tokens)), rng.randrange(len(tokens))
        tokens[i], tokens[j] = tokens[j], tokens[i]
    elif choice == 4:  # other encodings
        enc = rng.choice(("utf-16", "utf-8-sig", "utf-32", "cp1252"))
        return text.encode(enc, "replace")
    elif choice == 5:  # line endings, tabs, unicode
        return text.replace("\n", rng.choice(("\r\n", "\r", "\n\n", "\x0b"))).encode(
            "utf-8", "replace"
        )
    elif choice == 6:  # deep nesting
        depth = rng.choice((100, 1000, 100_000))
        i = rng.randrange(len(text) + 1)
        return (text[:i] + "[" * depth + "]" * depth * rng.randrange(2) + text[i:]).encode(
            "latin-1", "replace"
        )
    elif choice == 7:  # keywords swapped for other keywords
        words = ("CHANNELS 0", "CHANNELS 6", "JOINT", "End Site", "{", "}", "Frames: 30000000",
                 "Frame Time: 5e-324", "MOTION", "ROOT", "25", "0", "\x00", "é")  # fmt: skip
        i = rng.randrange(len(text) + 1)
        return (text[:i] + rng.choice(words) + text[i:]).encode("utf-8", "replace")
    else:
        return _byte_mutation(data, rng)
    sep = " " if " " in tokens[0:1] else "\n"
    return sep.join(tokens).encode("latin-1", "replace")


def _byte_mutation(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    if not b:
        return bytes(rng.randbytes(rng.randrange(64)))
    choice = rng.randrange(6)
    if choice == 0:  # truncation
        return bytes(b[: rng.randrange(len(b))])
    if choice == 1:  # bit flips
        for _ in range(rng.choice((1, 1, 2, 8))):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif choice == 2:  # interesting bytes
        for _ in range(rng.choice((1, 4))):
            b[rng.randrange(len(b))] = rng.choice((0, 0xFF, 0x7F, 0x80, 0x22, 0x5B))
    elif choice == 3:  # insert random bytes
        i = rng.randrange(len(b) + 1)
        b[i:i] = rng.randbytes(rng.choice((1, 8, 100)))
    elif choice == 4:  # delete a chunk
        i = rng.randrange(len(b))
        del b[i : i + rng.choice((1, 16, 512))]
    else:  # duplicate a chunk
        i = rng.randrange(len(b))
        chunk = b[i : i + rng.choice((4, 64, 1024))]
        b[i:i] = chunk * rng.choice((1, 3))
    return bytes(b)


def _mutate_json(value, rng: random.Random):
    """A copy of a JSON value with one random node replaced, removed or deepened."""
    if isinstance(value, dict) and value and rng.random() < 0.8:
        key = rng.choice(list(value))
        out = dict(value)
        r = rng.random()
        if r < 0.15:
            del out[key]
        elif r < 0.2:
            out[f"x{rng.randrange(9)}"] = rng.choice(JSON_VALUES)
        else:
            out[key] = _mutate_json(value[key], rng)
        return out
    if isinstance(value, list) and value and rng.random() < 0.8:
        out = list(value)
        i = rng.randrange(len(out))
        r = rng.random()
        if r < 0.1:
            del out[i]
        elif r < 0.15:
            out.extend(out[:1] * rng.choice((1, 100)))
        else:
            out[i] = _mutate_json(out[i], rng)
        return out
    r = rng.random()
    if r < 0.1:
        nested = 0
        for _ in range(rng.choice((70, 1000))):
            nested = [nested]
        return nested
    if r < 0.3 and isinstance(value, int | float) and not isinstance(value, bool):
        return rng.choice((value * 1e300, -value, value + 1, float("nan"), float("inf"), 2**31))
    return rng.choice(JSON_VALUES)


def _json_mutation(data: bytes, rng: random.Random) -> bytes:
    try:
        value = json.loads(data)
    except ValueError:
        return _text_mutation(data, rng)
    try:
        return json.dumps(_mutate_json(value, rng)).encode()
    except (RecursionError, ValueError):
        return data


def _npy_header(shape, descr: str) -> bytes:
    header = repr({"descr": descr, "fortran_order": False, "shape": tuple(shape)})
    header += " " * ((64 - (len(header) + 11) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin-1")


def _npz_mutation(data: bytes, rng: random.Random) -> bytes:
    """Forged members: a header's shape or dtype, values, sizes, compression."""
    import io

    import numpy as np

    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            members = {i.filename: zf.read(i) for i in zf.infolist()}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError):
        return _byte_mutation(data, rng)
    name = rng.choice(list(members))
    raw = members[name]
    try:
        array = np.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)
    except (ValueError, OSError, EOFError):
        array = None
    choice = rng.randrange(6)
    compress = zipfile.ZIP_STORED
    if choice == 0 and array is not None:  # header shape forged, data kept
        shape = list(array.shape) or [1]
        k = rng.randrange(len(shape))
        shape[k] = rng.choice((0, 10**9, 2**40, 2**62, shape[k] + 1, -1))
        members[name] = _npy_header(shape, array.dtype.str) + raw[-array.nbytes :]
    elif choice == 1 and array is not None:  # dtype forged
        descr = rng.choice(("|O", "<U0", "|V8", ">f4", "<f8", "<i8", "|b1", "<c16", "<M8[s]"))
        members[name] = _npy_header(array.shape, descr) + raw[-array.nbytes :]
    elif choice == 2 and array is not None and array.dtype.kind in "fiu" and array.size:
        with np.errstate(all="ignore"):
            bad = array.astype(np.float64 if array.dtype.kind == "f" else array.dtype)
        flat = bad.reshape(-1)
        values = (
            (np.nan, np.inf, -np.inf, 1e300)
            if bad.dtype.kind == "f"
            else (-2, -1, int(np.iinfo(bad.dtype).max))
            if bad.dtype.kind == "i"
            else (0, int(np.iinfo(bad.dtype).max))
        )
        flat[rng.randrange(flat.size)] = rng.choice(values)
        buffer = io.BytesIO()
        np.save(buffer, bad.astype(array.dtype) if array.dtype.kind != "f" else bad)
        members[name] = buffer.getvalue()
    elif choice == 3:  # a member replaced by another array
        buffer = io.BytesIO()
        other = rng.choice((np.zeros((0,)), np.array("x"), np.zeros((2, 2, 2)), np.int64(-2),
                            np.zeros((1, 10**6), np.uint8), np.array([b"ab"])))  # fmt: skip
        np.save(buffer, other)
        members[name] = buffer.getvalue()
    elif choice == 4:  # a zip bomb: deflated zeros that claim to be the member
        compress = zipfile.ZIP_DEFLATED
        if array is not None and rng.random() < 0.5:
            members[name] = _npy_header((10**8,), "<f8") + bytes(8 * 10**5)
    else:
        members.pop(name)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=compress) as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    return out.getvalue()


def _safetensors_mutation(data: bytes, rng: random.Random) -> bytes:
    if len(data) < 8:
        return _byte_mutation(data, rng)
    n = int.from_bytes(data[:8], "little")
    try:
        header = json.loads(data[8 : 8 + n])
    except ValueError:
        return _byte_mutation(data, rng)
    body = data[8 + n :]
    choice = rng.randrange(5)
    if choice == 0:  # header length forged
        return struct.pack("<Q", rng.choice((0, n - 1, n + 1, 2**40, 2**63))) + data[8:]
    if choice == 1:  # the metadata JSON
        meta = header.get("__metadata__", {})
        if "json" in meta:
            meta["json"] = _json_mutation(meta["json"].encode(), rng).decode("latin-1")
        else:
            header["__metadata__"] = _mutate_json(meta, rng)
    elif choice == 2:  # the tensor table: shapes, offsets, dtypes
        keys = [k for k in header if k != "__metadata__"]
        if keys:
            entry = header[rng.choice(keys)]
            field = rng.choice(("shape", "data_offsets", "dtype"))
            entry[field] = (
                rng.choice(("F64", "I8", "BOOL", "X", "F16"))
                if field == "dtype"
                else _mutate_json(entry[field], rng)
            )
    elif choice == 3:  # NaN / inf written into the data
        b = bytearray(body)
        if len(b) >= 4:
            i = rng.randrange(len(b) // 4) * 4
            b[i : i + 4] = struct.pack("<f", rng.choice((float("nan"), float("inf"))))
        body = bytes(b)
    else:
        return _byte_mutation(data, rng)
    text = json.dumps(header).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    return struct.pack("<Q", len(text)) + text + body


def mutate(seed: Seed, rng: random.Random) -> Seed:
    """One mutated copy of ``seed`` (one or two of its files changed)."""
    out = dict(seed)
    for _ in range(rng.choice((1, 1, 1, 2))):
        name = rng.choice(list(out))
        data = out[name]
        r = rng.random()
        try:
            if r < 0.15:
                out[name] = _byte_mutation(data, rng)
            elif name.endswith(".npz"):
                out[name] = _npz_mutation(data, rng)
            elif name.endswith(".safetensors"):
                out[name] = _safetensors_mutation(data, rng)
            elif name.endswith(".json"):
                out[name] = _json_mutation(data, rng) if r < 0.8 else _text_mutation(data, rng)
            else:
                out[name] = _text_mutation(data, rng)
        except Exception:  # noqa: BLE001 - a damaged input this mutation cannot rewrite
            out[name] = _byte_mutation(data, rng)
        out[name] = out[name][:MAX_INPUT_BYTES]  # repeated duplications can reach gigabytes
    return out


# --- the worker -----------------------------------------------------------------------------


def _finite(*arrays) -> bool:
    import numpy as np

    return all(bool(np.isfinite(np.asarray(a, dtype=np.float64)).all()) for a in arrays)


def _read(fmt: str, path: Path):
    """Run the format's reader on ``path``: (project error classes, result check)."""
    if fmt == "bvh":
        from core.data.bvh import load_bvh

        m = load_bvh(path)
        return _finite(m.joints, m.fps)
    if fmt == "ntu":
        from core.data.ntu import read_skeleton, sequence_to_motion

        m = sequence_to_motion(read_skeleton(path), persons=1)
        return _finite(m.joints, m.fps)
    if fmt == "npz":
        from core.motion import Motion

        m = Motion.load_npz(path)
        return _finite(m.joints, m.fps)
    if fmt == "model":
        from core.sampling import MotionSampler

        s = MotionSampler.load(path.with_suffix(".safetensors"))
        tensors = [t.detach().float().numpy() for t in s.generator.state_dict().values()]
        return _finite(s.fps, s.bone_lengths.numpy(), *tensors)
    if fmt == "training-state":
        from core.checkpoint import load_training_state

        state, meta = load_training_state(path)
        return isinstance(meta["iteration"], int)
    if fmt == "run":
        from core.checkpoint import read_metrics, read_run_json

        info = read_run_json(path.parent)
        rows, _ = read_metrics(path.parent)
        return _finite(info["fps"], info["bone_lengths"]) and all(
            isinstance(r["iteration"], int) for r in rows
        )
    if fmt == "cache":
        from core.data.dataset import load_cache

        ds = load_cache(path.parent)
        labels_ok = bool(((ds.labels >= 0) & (ds.labels < len(ds.class_names))).all())
        return labels_ok and _finite(
            ds.fps, ds.bone_lengths.numpy(), *[c.numpy() for c in ds.clips]
        )
    if fmt == "amass":
        from core.data.amass import read_amass_npz

        s = read_amass_npz(path)
        return _finite(s.poses, s.trans, s.fps)
    if fmt == "gta":
        from core.data.gta import read_gta_sample

        joints, label, fps = read_gta_sample(path)
        return _finite(joints, fps)
    if fmt == "babel":
        from core.data.amass import read_babel_json

        read_babel_json(path)
        return True
    if fmt == "humanact12":
        from core.data.humanact12 import action_pickle_clips, read_action_pickle

        data = read_action_pickle(path, trust_pickle=True)
        clips = list(action_pickle_clips(data, "humanact12", source=str(path)))
        return all(_finite(rep, joints, origin) for _, rep, joints, origin, _ in clips)
    raise ValueError(f"unknown format {fmt!r}")


def project_errors(fmt: str) -> tuple[type[Exception], ...]:
    """The error classes a reader of ``fmt`` may raise (anything else is a crash)."""
    from core.checkpoint import CheckpointError
    from core.data.amass import AMASSError, BABELError
    from core.data.bvh import BVHError
    from core.data.cache import CacheError
    from core.data.gta import GTAError
    from core.data.humanact12 import ActionPickleError, PickleRefusedError
    from core.data.ntu import NTUError
    from core.motion import MotionFileError

    return {
        "bvh": (BVHError,),
        "ntu": (NTUError,),
        "npz": (MotionFileError,),
        "model": (CheckpointError,),
        "training-state": (CheckpointError,),
        "run": (CheckpointError,),
        "cache": (CacheError,),
        "amass": (AMASSError,),
        "gta": (GTAError,),
        "babel": (BABELError,),
        "humanact12": (ActionPickleError, PickleRefusedError),
    }[fmt]


def _is_memory(exc: BaseException) -> bool:
    while exc is not None:
        if isinstance(exc, MemoryError) or "can't allocate memory" in str(exc):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def _address_space() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def worker(memory_gib: float) -> None:
    """Read requests (``FORMAT PATH`` lines) on stdin, answer one JSON line each."""
    import numpy as np
    import torch

    torch.set_num_threads(1)
    for fmt in FORMATS:  # import every reader before the limit is set
        project_errors(fmt)
    import core.data.dataset  # noqa: F401
    import core.sampling  # noqa: F401

    np.zeros(1)
    warnings.simplefilter("ignore")  # readers' numeric warnings would only fill the log
    out = os.fdopen(os.dup(sys.stdout.fileno()), "w")  # answers; anything printed goes to stderr
    sys.stdout = sys.stderr
    limit = _address_space() + int(memory_gib * (1 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (limit, resource.RLIM_INFINITY))
    print(json.dumps({"ready": True}), file=out, flush=True)
    for line in sys.stdin:
        fmt, _, path = line.rstrip("\n").partition(" ")
        try:
            ok = _read(fmt, Path(path))
            answer = {"class": "accepted" if ok else "nonfinite"}
        except project_errors(fmt) as exc:
            answer = {"class": "refused", "message": str(exc)[:300]}
            if _is_memory(exc) or "MemoryError" in str(exc):  # a blow-up the reader caught
                answer = {"class": "blowup", "message": str(exc)[:300]}
            elif "\n" in str(exc):
                answer = {"class": "crash", "message": "multi-line message: " + str(exc)[:300]}
        except BaseException as exc:  # noqa: BLE001 - everything else is what we count
            kind = "blowup" if _is_memory(exc) else "crash"
            tb = traceback.extract_tb(exc.__traceback__)
            where = f"{tb[-1].filename}:{tb[-1].lineno}" if tb else ""
            answer = {"class": kind, "message": f"{type(exc).__name__}: {str(exc)[:200]} @ {where}"}
        print(json.dumps(answer), file=out, flush=True)


class Worker:
    """A worker process, restarted when it hangs or dies."""

    def __init__(self, memory_gib: float, timeout: float) -> None:
        self.memory_gib, self.timeout = memory_gib, timeout
        self.proc: subprocess.Popen | None = None
        self.stderr = None

    def start(self) -> None:
        root = Path(__file__).resolve().parent.parent
        self.stderr = tempfile.TemporaryFile()  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "bench.fuzz", "--worker", "--memory-gib", str(self.memory_gib)],
            cwd=root, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.stderr,
            text=True, bufsize=1,
        )  # fmt: skip
        line = self.proc.stdout.readline()
        if not line.startswith('{"ready"'):
            raise RuntimeError(f"fuzz worker did not start: {line!r}")

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc.stdin.close()
            self.proc.stdout.close()
            self.proc = None
        if self.stderr is not None:
            self.stderr.close()
            self.stderr = None

    def run(self, fmt: str, path: Path) -> dict:
        if self.proc is None:
            self.start()
        self.proc.stdin.write(f"{fmt} {path}\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], self.timeout)
        if not ready:
            self.stop()
            return {"class": "hang", "message": f"no answer in {self.timeout:g} s"}
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            self.stderr.seek(0)
            tail = self.stderr.read()[-300:].decode("utf-8", "replace")
            self.stop()
            kind = "blowup" if "memory allocation" in tail else "crash"
            return {"class": kind, "message": f"worker died ({code}): {tail.strip()[-200:]}"}
        return json.loads(line)


# --- campaigns ------------------------------------------------------------------------------


def campaign(
    fmt: str, n: int, seed: int = 0, timeout: float = 20.0, memory_gib: float = 2.0, worker=None
) -> dict:
    """``n`` mutated inputs of ``fmt`` → counts per class and example messages."""
    rng = random.Random(f"{fmt}:{seed}")
    seeds = SEEDS[fmt]()
    own = worker is None
    worker = worker or Worker(memory_gib, timeout)
    counts: Counter = Counter()
    examples: dict[str, list[str]] = {}
    tmp = Path(tempfile.mkdtemp(prefix="fuzz-"))
    start = time.perf_counter()
    try:
        for i in range(n):
            case = mutate(rng.choice(seeds), rng)
            folder = tmp / str(i % 4)
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            for name, data in case.items():
                (folder / name).write_bytes(data)
            answer = worker.run(fmt, folder / next(iter(case)))
            counts[answer["class"]] += 1
            seen = examples.setdefault(answer["class"], [])
            if "message" in answer and len(seen) < 12:
                message = answer["message"].replace(str(folder) + "/", "")
                if message not in seen:
                    seen.append(message)
    finally:
        if own:
            worker.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        "format": fmt,
        "inputs": n,
        "seed": seed,
        "counts": {c: counts.get(c, 0) for c in CLASSES},
        "seconds": round(time.perf_counter() - start, 1),
        "examples": examples,
    }


def _cpu() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        name = next(ln.split(":", 1)[1].strip() for ln in out.splitlines() if "Model name" in ln)
    except (OSError, StopIteration):
        name = platform.processor()
    return f"{name}, {os.cpu_count()} cores"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m bench.fuzz", description=__doc__.split("\n")[0]
    )
    parser.add_argument("format", nargs="?", choices=(*FORMATS, "all"))
    parser.add_argument("--n", type=int, default=1000, help="inputs per format")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the JSON report here (default: stdout)")
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds per input")
    parser.add_argument("--memory-gib", type=float, default=2.0)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker(args.memory_gib)
        return 0
    if args.format is None:
        parser.error("name a format (or all)")
    formats = FORMATS if args.format == "all" else (args.format,)
    command = "python -m bench.fuzz " + " ".join(sys.argv[1:] if argv is None else argv)
    report = {"command": command, "cpu": _cpu(), "timeout_s": args.timeout,
              "memory_limit_gib": args.memory_gib, "formats": []}  # fmt: skip
    pool = Worker(args.memory_gib, args.timeout)
    try:
        for fmt in formats:
            result = campaign(fmt, args.n, args.seed, worker=pool)
            report["formats"].append(result)
            print(f"{fmt}: {result['counts']} in {result['seconds']} s", file=sys.stderr)
            if args.out:  # partial figures survive an interrupted campaign
                Path(args.out).write_text(json.dumps(report, indent=1) + "\n")
    finally:
        pool.stop()
    text = json.dumps(report, indent=1) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
