"""AMASS motions and BABEL action labels → SMPL 6D + translation clips and joint positions.

AMASS (one ``.npz`` per sequence, as released)
    ``poses`` (T, 156) SMPL-H axis-angle (also accepted: (T, 72) SMPL, (T, 165) SMPL-X),
    ``trans`` (T, 3) metres, ``mocap_framerate`` (or ``mocap_frame_rate``) frames per second;
    the world frame is Z up. Other fields (``betas``, ``gender``, ``dmpls``) are not read.
    The poses are truncated to SMPL: the first 66 values (root + 21 body joints) and 6 zeros
    for SMPL's two hand joints.

Resampling to 30 fps
    Output frame k samples time ``k / 30`` s while it lies within the sequence. Rotations
    are interpolated by quaternion slerp between the two neighbouring source frames (for an
    integer rate ratio, e.g. 120 → 30, every output frame is an exact source frame);
    translations linearly.

Frames
    AMASS is Z up; everything is rotated to Y up by ``(x, y, z) → (x, z, -y)`` (a rotation of
    −90° about X), applied to the root orientation and the translation. The root joint's
    position is ``trans + rest_pelvis`` (SMPL rotates the body about its pelvis).

Representation (``C = 6, V = 25``)
    Vertices 0–23: each SMPL joint's rotation relative to its parent, in 6D; vertex 24: the
    root (pelvis) position, horizontal components centred on the clip's mean, in its first
    three channels (the rest zero). Joint positions come from forward kinematics with a
    fixed rest skeleton (`load_rest_joints`, ``resources/smpl_rest_joints.json`` by default).

BABEL (``train.json``, ``val.json``, ... as released)
    ``{babel_sid: {"feat_p": "<AMASS path of the .npz>", "dur": seconds,
    "seq_ann": {"labels": [{"act_cat": [...], ...}]},
    "frame_ann": {"labels": [{"act_cat": [...], "start_t": s, "end_t": e, ...}]} | null}}``.
    A sequence with frame annotations gives one segment per frame label, frames
    ``round(start_t · 30) … round(end_t · 30) − 1`` (rounded half up); one whose ``frame_ann`` is null gives
    one segment over the whole sequence with its sequence labels.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from core import schema
from core.data.cache import Clip
from core.data.sources import (
    Adapter,
    DataSource,
    Option,
    PrepareError,
    Skipped,
    register,
    rot6d_extra,
)
from core.geometry import (
    UP_AXIS_TO_Y_UP,
    axis_angle_to_matrix,
    forward_kinematics,
    matrix_to_rot6d,
    resample_rotations,
)
from core.npz import read_npz
from core.representations import rest_offsets_from_joints
from core.skeleton import SMPL24

TARGET_FPS = 30.0
SMPL_POSE_VALUES = 72
BODY_POSE_VALUES = 66  # root + 21 body joints; SMPL-H and SMPL-X share this prefix
ACCEPTED_POSE_WIDTHS = (72, 156, 165)
RESOURCES = Path(__file__).resolve().parents[2] / "resources"
REST_JOINTS_FILE = RESOURCES / "smpl_rest_joints.json"


class AMASSError(ValueError):
    """An AMASS ``.npz`` does not follow the released layout."""


class BABELError(ValueError):
    """A BABEL label file does not follow the released layout."""


# --- rest skeleton and forward kinematics ----------------------------------------------------


def load_rest_joints(path: str | os.PathLike | None = None) -> np.ndarray:
    """``(24, 3)`` SMPL rest joint positions in metres (SMPL's template frame, Y up).

    The JSON holds ``{"joint_names": [24 names in SMPL order], "joints": [[x, y, z], ...]}``.
    """
    path = Path(path) if path is not None else REST_JOINTS_FILE
    try:
        info = schema.read_json_file(path, AMASSError, what="rest skeleton")
        joints = np.asarray(info["joints"], dtype=np.float64)
        names = tuple(info.get("joint_names", SMPL24.joint_names))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(
            f"{path}: expected a JSON rest skeleton with 24 'joints' ({exc})"
        ) from None
    if joints.shape != (24, 3) or not np.isfinite(joints).all():
        raise ValueError(f"{path}: 'joints' has shape {joints.shape}, expected (24, 3) finite")
    if names != SMPL24.joint_names:
        raise ValueError(f"{path}: 'joint_names' must list the 24 SMPL joints in SMPL order")
    return joints


def smpl_features(
    poses: np.ndarray,
    root_position: np.ndarray,
    rest_joints: np.ndarray,
    to_y_up: np.ndarray | None = None,
    centre: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SMPL axis-angle poses → (6D + translation, joint positions, removed origin).

    Args:
        poses: ``(T, 72)`` axis-angle, SMPL joint order.
        root_position: ``(T, 3)`` world position of the pelvis (before ``to_y_up``).
        rest_joints: ``(24, 3)`` rest skeleton.
        to_y_up: ``(3, 3)`` rotation applied to the world (root orientation and position).
        centre: subtract the mean horizontal (x, z) root position from the translation.
    Returns:
        ``(T, 25, 6)`` float32 representation, ``(T, 24, 3)`` float32 joints (world, Y up,
        not centred), ``(3,)`` origin with ``joints ≈ FK(representation) + origin``.
    """
    frames = poses.shape[0]
    aa = torch.from_numpy(np.asarray(poses, dtype=np.float64).reshape(frames, 24, 3))
    rot = axis_angle_to_matrix(aa)  # (T, 24, 3, 3)
    root_position = np.asarray(root_position, dtype=np.float64)
    if to_y_up is not None:
        c = torch.from_numpy(np.asarray(to_y_up, dtype=np.float64))
        rot = torch.cat([(c @ rot[:, 0])[:, None], rot[:, 1:]], dim=1)
        root_position = root_position @ np.asarray(to_y_up, dtype=np.float64).T
    offsets = rest_offsets_from_joints(
        torch.from_numpy(np.asarray(rest_joints, np.float64)), SMPL24
    )
    joints = forward_kinematics(rot, offsets, torch.from_numpy(root_position), SMPL24).numpy()
    origin = np.zeros(3)
    if centre and frames:
        origin[[0, 2]] = root_position[:, [0, 2]].mean(0)
    translation = np.zeros((frames, 1, 6))
    translation[:, 0, :3] = root_position - origin
    rep = np.concatenate([matrix_to_rot6d(rot).numpy(), translation], axis=1)
    return rep.astype(np.float32), joints.astype(np.float32), origin.astype(np.float32)


def bone_lengths_of(joints: np.ndarray) -> np.ndarray:
    """``(P, T, J, 3)`` → ``(P, J)`` mean bone lengths (SMPL hierarchy; root 0)."""
    parents = np.array([max(p, 0) for p in SMPL24.parents])
    return np.linalg.norm(joints - joints[..., parents, :], axis=-1).mean(-2)


# --- AMASS ------------------------------------------------------------------------------------


@dataclass
class SMPLSequence:
    """Axis-angle SMPL poses ``(T, 72)``, translation ``(T, 3)`` metres, frame rate."""

    poses: np.ndarray
    trans: np.ndarray
    fps: float
    source: str = "<array>"

    @property
    def num_frames(self) -> int:
        return self.poses.shape[0]


def truncate_to_smpl(poses: np.ndarray) -> np.ndarray:
    """SMPL-H / SMPL-X / SMPL ``(T, D)`` → SMPL ``(T, 72)``: first 66 values + 6 zeros."""
    poses = np.asarray(poses, dtype=np.float64)
    out = np.zeros((poses.shape[0], SMPL_POSE_VALUES))
    out[:, :BODY_POSE_VALUES] = poses[:, :BODY_POSE_VALUES]
    return out


_RATE_KEYS = ("mocap_framerate", "mocap_frame_rate")


def read_amass_npz(path: str | os.PathLike) -> SMPLSequence:
    """Read one AMASS sequence (``allow_pickle=False``; SMPL-H truncated to SMPL)."""
    path = Path(path)
    npz = read_npz(path, AMASSError, (), ("poses", "trans", *_RATE_KEYS), "AMASS .npz file")
    rate_key = next((k for k in _RATE_KEYS if k in npz), None)
    missing = [k for k in ("poses", "trans") if k not in npz] + (
        [] if rate_key else ["mocap_framerate"]
    )
    if missing:
        raise AMASSError(f"{path}: missing field(s) {', '.join(missing)}; expected poses "
                         "(T, 156), trans (T, 3) and mocap_framerate")  # fmt: skip
    for key in ("poses", "trans", rate_key):
        if npz[key].dtype.kind not in "fiu":
            raise AMASSError(f"{path}: field {key!r} holds {npz[key].dtype}, expected numbers")
    if npz[rate_key].size != 1:
        raise AMASSError(f"{path}: field {rate_key!r} has shape {npz[rate_key].shape}, "
                         "expected one number")  # fmt: skip
    with np.errstate(all="ignore"):
        poses = npz["poses"].astype(np.float64)
        trans = npz["trans"].astype(np.float64)
        fps = float(npz[rate_key].reshape(()))
    if poses.ndim != 2 or poses.shape[1] not in ACCEPTED_POSE_WIDTHS:
        raise AMASSError(f"{path}: field 'poses' has shape {poses.shape}, expected (T, 156) "
                         "(SMPL-H), (T, 72) or (T, 165)")  # fmt: skip
    if trans.shape != (poses.shape[0], 3):
        raise AMASSError(
            f"{path}: field 'trans' has shape {trans.shape}, expected ({poses.shape[0]}, 3)"
        )
    if not (math.isfinite(fps) and 1 <= fps <= 10_000):
        raise AMASSError(f"{path}: field '{rate_key}' is {fps}, expected a frame rate in "
                         "1..10000")  # fmt: skip
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise AMASSError(f"{path}: 'poses' or 'trans' holds non-finite values")
    if poses.shape[0] == 0:
        raise AMASSError(f"{path}: no frames")
    return SMPLSequence(truncate_to_smpl(poses), trans, fps, str(path))


def resample_smpl(sequence: SMPLSequence, fps: float = TARGET_FPS) -> SMPLSequence:
    """Slerp joint rotations / interpolate translation onto the ``k / fps`` time grid
    (`core.geometry.resample_rotations`)."""
    frames = sequence.num_frames
    poses, trans = resample_rotations(
        sequence.poses.reshape(frames, 24, 3), sequence.trans, sequence.fps, fps
    )
    return SMPLSequence(poses.reshape(-1, SMPL_POSE_VALUES), trans, fps, sequence.source)


def amass_features(
    sequence: SMPLSequence, rest_joints: np.ndarray, centre: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`smpl_features` for an AMASS sequence (Z up → Y up, root = trans + rest pelvis)."""
    root = sequence.trans + rest_joints[0]
    return smpl_features(sequence.poses, root, rest_joints, UP_AXIS_TO_Y_UP["z"], centre)


# --- BABEL -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BabelSegment:
    start_t: float
    end_t: float
    categories: tuple[str, ...]


@dataclass
class BabelSequence:
    babel_sid: str
    feat_p: str
    duration: float
    segments: list[BabelSegment]
    source: str


def _labels(entry: dict, key: str, where: str) -> list[dict] | None:
    ann = entry.get(key)
    if ann is None:
        return None
    if not isinstance(ann, dict) or not isinstance(ann.get("labels"), list):
        raise BABELError(f"{where}: field {key!r} must be null or an object with a 'labels' list")
    return ann["labels"]


def _categories(label: dict, where: str) -> tuple[str, ...]:
    cats = label.get("act_cat")
    if cats is None:
        return ()
    if not isinstance(cats, list) or not all(isinstance(c, str) for c in cats):
        raise BABELError(f"{where}: 'act_cat' must be a list of category names, got {cats!r}")
    return tuple(cats)


def _seconds(label: dict, key: str, where: str) -> float:
    value = label.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise BABELError(f"{where}: {key!r} must be a number of seconds, got {value!r}")
    return float(value)


def read_babel_json(path: str | os.PathLike) -> list[BabelSequence]:
    """Parse one BABEL label file into sequences and their labelled segments."""
    path = Path(path)
    raw = schema.read_json_file(path, BABELError, max_bytes=1 << 30, what="BABEL label file")
    if not isinstance(raw, dict):
        raise BABELError(f"{path}: expected an object {{babel_sid: sequence}}")
    out = []
    for sid, entry in raw.items():
        where = f"{path}: sequence {sid}"
        if not isinstance(entry, dict):
            raise BABELError(f"{where}: expected an object")
        feat_p = entry.get("feat_p")
        if not isinstance(feat_p, str) or not feat_p:
            raise BABELError(f"{where}: 'feat_p' must be the AMASS path of the sequence")
        duration = _seconds(entry, "dur", where)
        segments = []
        frame_labels = _labels(entry, "frame_ann", where)
        if frame_labels is not None:
            for i, label in enumerate(frame_labels):
                w = f"{where}: frame_ann label {i}"
                if not isinstance(label, dict):
                    raise BABELError(f"{w}: expected an object")
                start, end = _seconds(label, "start_t", w), _seconds(label, "end_t", w)
                segments.append(BabelSegment(start, end, _categories(label, w)))
        else:
            seq_labels = _labels(entry, "seq_ann", where) or []
            cats: list[str] = []
            for i, label in enumerate(seq_labels):
                if not isinstance(label, dict):
                    raise BABELError(f"{where}: seq_ann label {i}: expected an object")
                cats += [
                    c for c in _categories(label, f"{where}: seq_ann label {i}") if c not in cats
                ]
            if cats:
                segments.append(BabelSegment(0.0, duration, tuple(cats)))
        out.append(BabelSequence(str(sid), feat_p, duration, segments, str(path)))
    return out


def segment_frames(segment: BabelSegment, fps: float, num_frames: int) -> tuple[int, int]:
    """``[start, stop)`` frame range of a segment: ``start_t·fps`` and ``end_t·fps`` rounded
    half up, clipped to the sequence."""
    start = max(0, min(num_frames, math.floor(segment.start_t * fps + 0.5)))
    stop = max(start, min(num_frames, math.floor(segment.end_t * fps + 0.5)))
    return start, stop


def category_counts(sequences: list[BabelSequence]) -> Counter:
    return Counter(c for s in sequences for seg in s.segments for c in set(seg.categories))


def top_categories(sequences: list[BabelSequence], k: int = 120, exclude=()) -> tuple[str, ...]:
    """The ``k`` categories with the most segments (ties by name), in that order."""
    counts = category_counts(sequences)
    ranked = sorted((c for c in counts if c not in set(exclude)), key=lambda c: (-counts[c], c))
    return tuple(ranked[:k])


def read_category_file(path: str | os.PathLike) -> tuple[str, ...]:
    """Categories from a text file (one a line; blank lines and ``#`` comments ignored) or a
    JSON list."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise BABELError(f"{path}: cannot read the category list ({exc})") from None
    if path.suffix.lower() == ".json":
        cats = schema.parse_json(text, str(path), BABELError)
        if not isinstance(cats, list) or not all(isinstance(c, str) for c in cats):
            raise BABELError(f"{path}: expected a JSON list of category names")
    else:
        cats = [line.split("#", 1)[0].strip() for line in text.splitlines()]
        cats = [c for c in cats if c]
    if len(set(cats)) != len(cats):
        raise BABELError(f"{path}: categories are listed more than once")
    if not cats:
        raise BABELError(f"{path}: no categories listed")
    return tuple(cats)


def resolve_feat_path(feat_p: str, amass_root: str | os.PathLike) -> Path:
    """Find a BABEL ``feat_p`` under an AMASS root: the path itself, then with its leading
    folders dropped one at a time (releases differ in how many dataset folders lead)."""
    root = Path(amass_root)
    parts = Path(feat_p.replace("\\", "/")).parts
    for i in range(len(parts)):
        candidate = root.joinpath(*parts[i:])
        if candidate.is_file():
            return candidate
    raise AMASSError(f"{feat_p}: AMASS file not found under {root}")


# --- the babel data source ----------------------------------------------------------------


def babel_adapter(source: Path, persons: int | None, split: str | None, *, amass: str | None = None,
                  categories: str | None = None, top_k: int = 120, fps: float | None = None,
                  rest_joints: str | None = None, multi_label: str = "first", min_frames: int = 1,
                  **_) -> Adapter:  # fmt: skip
    if persons not in (None, 1):
        raise PrepareError("babel: one person per clip; --persons must be 1")
    if multi_label not in ("first", "all"):
        raise PrepareError("babel: --multi-label must be 'first' or 'all'")
    fps = fps or TARGET_FPS
    splits = (
        split.split(",")
        if split
        else [s for s in ("train", "val") if (source / f"{s}.json").is_file()]
    )
    if not splits:
        raise PrepareError(f"{source}: no BABEL train.json / val.json; name the files with --split")
    label_files = [source / f"{s}.json" for s in splits]
    for f in label_files:
        if not f.is_file():
            raise PrepareError(f"{f}: BABEL label file not found")
    per_split = {s: read_babel_json(f) for s, f in zip(splits, label_files, strict=True)}
    if categories:
        class_names = read_category_file(categories)
        how = f"from {categories}"
    else:
        ranking = per_split.get("train") or [q for seqs in per_split.values() for q in seqs]
        class_names = top_categories(ranking, top_k)
        how = f"the {top_k} most frequent in {'train' if 'train' in per_split else 'all'} segments"
    wanted = set(class_names)
    rest = load_rest_joints(rest_joints)
    amass_root = Path(amass) if amass else source
    work = [(s, q) for s in splits for q in per_split[s]]
    used_files: list[Path] = []

    def run(tick) -> Iterator[Clip | Skipped]:
        for split_name, seq in work:
            tick(1)
            segments = []
            for i, seg in enumerate(seq.segments):
                cats = [c for c in seg.categories if c in wanted]
                for c in cats if multi_label == "all" else cats[:1]:
                    segments.append((i, seg, c))
            if not segments:
                continue
            try:
                path = resolve_feat_path(seq.feat_p, amass_root)
                used_files.append(path)
                smpl = resample_smpl(read_amass_npz(path), fps)
            except (ValueError, OSError) as exc:
                yield Skipped(f"{seq.source}#{seq.babel_sid}", str(exc))
                continue
            for i, seg, cat in segments:
                start, stop = segment_frames(seg, fps, smpl.num_frames)
                if stop - start < max(1, min_frames):
                    yield Skipped(f"{seq.source}#{seq.babel_sid}/{i}",
                                  f"segment {seg.start_t:g}-{seg.end_t:g} s has {stop - start} "
                                  f"frames at {fps:g} fps (< {max(1, min_frames)})")  # fmt: skip
                    continue
                part = type(smpl)(smpl.poses[start:stop], smpl.trans[start:stop], fps, smpl.source)
                rep, joints, origin = amass_features(part, rest)
                yield Clip(
                    name=f"{seq.babel_sid}/{i}/{cat}", split=split_name, label=cat,
                    data=rep[None], joints=joints[None],
                    bone_lengths=bone_lengths_of(joints[None]), origin=origin,
                )  # fmt: skip

    return Adapter(
        dataset="babel", name=f"babel-{len(class_names)}", skeleton=SMPL24,
        representation="rot6d", persons=1, fps=fps, total=len(work), unit="seq", run=run,
        source_files=lambda: label_files + sorted(set(used_files))
        + ([Path(categories)] if categories else []),
        class_names=class_names,
        options={"splits": splits, "categories": how, "multi_label": multi_label,
                 "min_frames": min_frames, "amass_root": str(amass_root),
                 "rotation_resampling": "slerp"},
        extra=rot6d_extra(rest),
    )  # fmt: skip


REST_JOINTS_OPTION = Option(
    "rest_joints", metavar="JSON",
    help="SMPL rest skeleton (default resources/smpl_rest_joints.json)",
)  # fmt: skip

register(
    DataSource(
        name="babel",
        description="AMASS .npz motions with BABEL action labels (SMPL, 6D + translation)",
        options=(
            Option("amass", metavar="DIR", help="AMASS root (default: --source)"),
            Option(
                "categories",
                metavar="FILE",
                help="category list (one a line, or a JSON list); default: the --top-k most "
                "frequent categories",
            ),  # fmt: skip
            Option(
                "top_k",
                int,
                120,
                help="without --categories: keep the K most frequent categories (default 120)",
            ),  # fmt: skip
            Option(
                "multi_label",
                default="first",
                choices=("first", "all"),
                help="a segment with several kept categories gives one clip for the first "
                "(default) or one per category",
            ),  # fmt: skip
            Option(
                "min_frames", int, 1, help="skip segments with fewer frames (default 1)"
            ),  # fmt: skip
            Option("fps", float, help="resample to this rate (default 30)"),
            REST_JOINTS_OPTION,
        ),
        adapter=babel_adapter,
        persons_help="1",
        split_help="comma-separated label files (default train,val)",
    )
)
