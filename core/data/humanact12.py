"""HumanAct12 and NTU-13 (the ACTOR / VIBE pickles) → SMPL 6D + translation clips.

Layout read (``humanact12poses.pkl``; the NTU-13 VIBE pickle is read with the same layout)::

    {"poses": [ (T_i, 72) axis-angle SMPL poses, ... ],
     "joints3D": [ (T_i, 24, 3) joint positions, metres, ... ],
     "y": [ label of each clip, ... ]}

Pickles run code while they load. They are read only when the caller names the file and
passes ``trust_pickle=True``, and even then through `RestrictedUnpickler`, which resolves
no global except numpy's array / dtype / scalar reconstructors: lists, dicts, tuples,
numbers and strings need none. Anything else (``os.system``, ``builtins.eval`` …) raises
`PickleRefusedError` before it is called.

Per clip: the translation is ``joints3D[:, 0]`` (the pelvis), the rotations are the poses;
the up axis is detected once for the whole file from head − pelvis in ``joints3D`` (VIBE
output is camera space, Y down) and the clip is rotated to Y up. The joint positions kept
are ``joints3D`` (rotated), not forward kinematics of the rest skeleton.
"""

from __future__ import annotations

import importlib
import io
import math
import os
import pickle
import pickletools
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from core.data.amass import (
    REST_JOINTS_OPTION,
    bone_lengths_of,
    load_rest_joints,
    smpl_features,
)
from core.data.cache import Clip
from core.data.ntu import NTU_SUBSETS
from core.data.sources import (
    Adapter,
    DataSource,
    Option,
    PrepareError,
    Skipped,
    register,
    rot6d_extra,
)
from core.geometry import detect_up_axis, up_axis_rotation
from core.skeleton import SMPL24

# Action2Motion / ACTOR's HumanAct12 coarse labels, index = label value (check against the
# release's label list: see docs/datasets.md).
HUMANACT12_CLASSES = (
    "warm_up", "walk", "run", "jump", "drink", "lift_dumbbell", "sit", "eat",
    "turn steering wheel", "phone", "boxing", "throw",
)  # fmt: skip
NTU13_CLASSES = NTU_SUBSETS["ntu13"].class_names
LAYOUTS = {"humanact12": HUMANACT12_CLASSES, "ntu13": NTU13_CLASSES}
# Frame rates recorded for the pickles (not resampled; uncertain for HumanAct12, see
# docs/datasets.md); --fps overrides.
ACTION_PICKLE_FPS = {"humanact12": 20.0, "ntu13": 30.0}


class PickleRefusedError(ValueError):
    """A pickle was not read: not trusted by the caller, or it asks for a forbidden global."""


class ActionPickleError(ValueError):
    """A trusted pickle does not follow the ``poses`` / ``joints3D`` / ``y`` layout."""


_ALLOWED_GLOBALS = {
    ("numpy._core.multiarray", "_reconstruct"),  # arrays, protocols 0-4
    ("numpy._core.multiarray", "scalar"),  # numpy scalars
    ("numpy._core.numeric", "_frombuffer"),  # arrays, protocol 5
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("_codecs", "encode"),  # bytes in protocols 0-2: encode(text, "latin1")
}
# Pickles written by numpy 1.x name `numpy.core`; numpy 2 moved it to `numpy._core`.
_MODULE_ALIASES = {
    "numpy.core.multiarray": "numpy._core.multiarray",
    "numpy.core.numeric": "numpy._core.numeric",
}


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves only numpy arrays, dtypes and scalars; every other global is refused. An
    array the pickle asks numpy to allocate (``_reconstruct``) may not be larger than the
    pickle itself (numpy's own pickles ask for an empty one, then fill it)."""

    limit = 0  # bytes: the size of the pickle being read

    def find_class(self, module: str, name: str):
        module = _MODULE_ALIASES.get(module, module)
        if (module, name) == ("numpy._core.multiarray", "_reconstruct"):
            return self._reconstruct
        if (module, name) in _ALLOWED_GLOBALS:
            return getattr(importlib.import_module(module), name)
        raise PickleRefusedError(
            f"refused to load global {module}.{name}: only numpy arrays, dtypes, lists, dicts, "
            "numbers and strings are allowed"
        )

    def _reconstruct(self, subtype, shape, dtype):
        shape = tuple(int(d) for d in (shape if isinstance(shape, tuple | list) else (shape,)))
        if math.prod(shape) * np.dtype(dtype).itemsize > self.limit:
            raise ActionPickleError(f"an array of shape {shape} is larger than the pickle")
        return np._core.multiarray._reconstruct(subtype, shape, dtype)

    def persistent_load(self, pid):
        raise PickleRefusedError("refused a persistent reference: not allowed in a data pickle")


def _check_memo_indices(data: bytes, source: str) -> None:
    """A memo index larger than the pickle makes the unpickler allocate a memo table of that
    size (gigabytes for a 32-bit index): refuse one before unpickling."""
    try:
        for op, arg, _ in pickletools.genops(data):
            if op.name in ("PUT", "BINPUT", "LONG_BINPUT") and not 0 <= int(arg) <= len(data):
                raise ActionPickleError(f"{source}: memo index {arg} is larger than the pickle")
            if op.name == "STOP":
                return
    except ActionPickleError:
        raise
    except Exception as exc:  # noqa: BLE001 - a damaged pickle raises almost anything
        text = " ".join(str(exc).split())[:200]
        raise ActionPickleError(f"{source}: not a readable pickle ({text})") from None


def restricted_loads(data: bytes, source: str = "<bytes>"):
    _check_memo_indices(data, source)
    unpickler = RestrictedUnpickler(io.BytesIO(data), encoding="latin1")
    unpickler.limit = len(data)
    try:
        return unpickler.load()
    except PickleRefusedError as exc:
        raise PickleRefusedError(f"{source}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - a damaged pickle raises almost anything
        text = " ".join(str(exc).split())[:200]  # one line, whatever the pickle held
        raise ActionPickleError(
            f"{source}: not a readable pickle ({type(exc).__name__}: {text})"
        ) from None


def read_action_pickle(path: str | os.PathLike, *, trust_pickle: bool = False) -> dict:
    """Read a HumanAct12 / NTU-13 pickle (only with ``trust_pickle=True``)."""
    path = Path(path)
    if not trust_pickle:
        raise PickleRefusedError(
            f"{path}: this is a pickle, and loading a pickle can run code; read it only if you "
            "trust where it comes from, by naming the file and passing trust_pickle=True "
            "(--trust-pickle on the command line). It is then read with a restricted "
            "unpickler that allows numpy arrays, lists, dicts, numbers and strings only."
        )
    if path.is_dir():
        raise ActionPickleError(f"{path}: is a folder; name the .pkl file itself")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ActionPickleError(f"{path}: file not found") from None
    except OSError as exc:
        raise ActionPickleError(f"{path}: cannot read ({exc.strerror or exc})") from None
    obj = restricted_loads(data, str(path))
    if not isinstance(obj, dict):
        raise ActionPickleError(f"{path}: expected a dict with 'poses', 'joints3D' and 'y', "
                                f"found {type(obj).__name__}")  # fmt: skip
    missing = [k for k in ("poses", "joints3D", "y") if k not in obj]
    if missing:
        raise ActionPickleError(f"{path}: missing key(s) {', '.join(missing)}; expected "
                                "'poses', 'joints3D' and 'y'")  # fmt: skip
    for key in ("poses", "joints3D", "y"):
        value = obj[key]
        if not isinstance(value, list | tuple | np.ndarray) or getattr(value, "ndim", 1) == 0:
            raise ActionPickleError(f"{path}: '{key}' is {type(obj[key]).__name__}, expected "
                                    "a list with one entry per clip")  # fmt: skip
    for key in ("poses", "joints3D"):  # arrays only: nested lists can share references
        if not all(isinstance(a, np.ndarray) and a.dtype.kind in "fiu" for a in obj[key]):
            raise ActionPickleError(f"{path}: '{key}' holds entries that are not numeric "
                                    "numpy arrays")  # fmt: skip
    if not all(isinstance(y, int | np.integer | np.ndarray) and np.size(y) == 1 for y in obj["y"]):
        raise ActionPickleError(f"{path}: 'y' holds entries that are not single integers")
    n = len(obj["poses"])
    if len(obj["joints3D"]) != n or len(obj["y"]) != n:
        raise ActionPickleError(f"{path}: 'poses', 'joints3D' and 'y' have {n}, "
                                f"{len(obj['joints3D'])} and {len(obj['y'])} entries")  # fmt: skip
    return obj


def class_index(label, layout: str, source: str, i: int) -> int:
    """A clip's class index: ``y`` as an index, or (NTU-13) an NTU action ID."""
    classes = LAYOUTS[layout]
    try:
        value = int(np.asarray(label).reshape(()))
    except (TypeError, ValueError, OverflowError):
        raise ActionPickleError(f"{source}: clip {i}: label {label!r} is not an integer") from None
    if 0 <= value < len(classes):
        return value
    if layout == "ntu13":
        index = NTU_SUBSETS["ntu13"].label_of(value)
        if index is not None:
            return index
    raise ActionPickleError(f"{source}: clip {i}: label {value} is outside 0..{len(classes) - 1}")


def action_pickle_clips(
    data: dict,
    layout: str = "humanact12",
    rest_joints: np.ndarray | None = None,
    up_axis: str = "auto",
    source: str = "<pickle>",
):
    """Yield ``(index, rep (T, 25, 6), joints (T, 24, 3), origin (3,), class index)``."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    rest = load_rest_joints() if rest_joints is None else rest_joints
    joints_all = []
    for i, (poses, joints) in enumerate(zip(data["poses"], data["joints3D"], strict=True)):
        try:
            poses = np.asarray(poses, dtype=np.float64)
            joints = np.asarray(joints, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ActionPickleError(f"{source}: clip {i}: poses / joints3D are not numeric "
                                    f"arrays ({exc})") from None  # fmt: skip
        t = poses.shape[0] if poses.ndim == 2 else -1
        if poses.ndim != 2 or poses.shape[1] != 72 or joints.shape != (t, 24, 3) or t == 0:
            raise ActionPickleError(f"{source}: clip {i}: poses {poses.shape} and joints3D "
                                    f"{joints.shape}, expected (T, 72) and (T, 24, 3), T ≥ 1")  # fmt: skip
        if not (np.isfinite(poses).all() and np.isfinite(joints).all()):
            raise ActionPickleError(f"{source}: clip {i}: non-finite values")
        joints_all.append(joints)
    if up_axis == "auto":
        up_axis = detect_up_axis(np.concatenate([j[:, 15] - j[:, 0] for j in joints_all]))
    c = up_axis_rotation(up_axis)
    for i, (poses, joints) in enumerate(zip(data["poses"], joints_all, strict=True)):
        label = class_index(data["y"][i], layout, source, i)
        with np.errstate(all="ignore"):
            rep, _, origin = smpl_features(np.asarray(poses, np.float64), joints[:, 0], rest, c)
            joints = (joints @ c.T).astype(np.float32)
        if not (np.isfinite(rep).all() and np.isfinite(origin).all() and np.isfinite(joints).all()):
            raise ActionPickleError(f"{source}: clip {i}: values too large (the features "
                                    "overflow)")  # fmt: skip
        yield i, rep, joints, origin, label


# --- the humanact12 data source -----------------------------------------------------------


def humanact12_adapter(source: Path, persons: int | None, split: str | None, *,
                       trust_pickle: bool = False, layout: str = "humanact12",
                       rest_joints: str | None = None, up_axis: str = "auto",
                       fps: float | None = None, **_) -> Adapter:  # fmt: skip
    if persons not in (None, 1):
        raise PrepareError("humanact12: one person per clip; --persons must be 1")
    if source.is_dir():
        raise PrepareError(f"{source}: name the pickle file itself (e.g. humanact12poses.pkl): "
                           "pickles are read only from a file named on the command line")  # fmt: skip
    if layout not in LAYOUTS:
        raise PrepareError(f"--layout must be one of {', '.join(LAYOUTS)}")
    data = read_action_pickle(source, trust_pickle=trust_pickle)
    rest = load_rest_joints(rest_joints)
    classes = LAYOUTS[layout]

    def run(tick) -> Iterator[Clip | Skipped]:
        for i, rep, joints, origin, label in action_pickle_clips(
            data, layout, rest, up_axis, str(source)
        ):
            tick(1)
            yield Clip(f"{source.stem}/{i}", split or "train", classes[label], rep[None],
                       joints[None], bone_lengths_of(joints[None]), origin)  # fmt: skip

    return Adapter(
        dataset="humanact12", name=layout, skeleton=SMPL24, representation="rot6d",
        persons=1, fps=fps or ACTION_PICKLE_FPS[layout], total=len(data["poses"]),
        unit="clip", run=run, source_files=lambda: [source], class_names=classes,
        options={"layout": layout, "up_axis": up_axis}, extra=rot6d_extra(rest),
    )  # fmt: skip


TRUST_PICKLE_OPTION = Option(
    "trust_pickle", bool,
    help="allow reading pickles (restricted unpickler: numpy arrays and plain containers only)",
)  # fmt: skip
UP_AXIS_OPTION = Option(
    "up_axis", default="auto", choices=("auto", "y", "-y", "z", "-z"),
    help="the data's up axis (default auto: detected from the poses)",
)  # fmt: skip

register(
    DataSource(
        name="humanact12",
        description="HumanAct12 / NTU-13 action pickles (SMPL joint rotations, 6D + translation)",
        options=(
            TRUST_PICKLE_OPTION,
            Option(
                "layout",
                default="humanact12",
                choices=tuple(LAYOUTS),
                help="the class list of the pickle (default humanact12)",
            ),  # fmt: skip
            REST_JOINTS_OPTION,
            UP_AXIS_OPTION,
            Option(
                "fps", float, help="the rate recorded in the cache (default 20, ntu13 layout 30)"
            ),  # fmt: skip
        ),
        adapter=humanact12_adapter,
        persons_help="1",
        split_help="the split of every clip (default train)",
    )
)
