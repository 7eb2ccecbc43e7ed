"""NTU RGB+D 60 / 120 raw ``.skeleton`` files → `Motion`.

The text layout (one record per line, values separated by spaces)::

    <frame count>
    per frame:
        <body count>
        per body:
            bodyID clipedEdges handLeftConfidence handLeftState handRightConfidence
                handRightState isRestricted leanX leanY trackingState      (10 values)
            <joint count>                                                  (25)
            per joint: x y z depthX depthY colorX colorY
                orientationW orientationX orientationY orientationZ trackingState  (12 values)

`parse_skeleton_text` / `read_skeleton` read it into an `NTUSequence` (one track per body
ID, ``NaN`` where the body was not detected). Any deviation raises `NTUError`, whose
message names the file, the line and what was expected there.

`sequence_to_motion` keeps up to ``persons`` bodies (those detected in the most frames),
fills every gap by linear interpolation between the last valid frame before it and the
first valid frame after it (leading / trailing gaps hold the nearest valid frame), and
optionally smooths along time with a Gaussian (σ = 3 frames in the reference setting).
Positions stay in Kinect camera space: metres, Y up, Z pointing away from the sensor.

Sample names ``SsssCcccPpppRrrrAaaa`` (setup, camera, performer, replication, action) are
parsed by `parse_sample_name`; `ntu_split` assigns the cross-subject, cross-setup and
cross-view splits, and `NTU_SUBSETS` holds the class lists of NTU-1P, NTU-2P and NTU-13.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.data.cache import Clip
from core.data.sources import (
    Adapter,
    DataSource,
    Option,
    PrepareError,
    Skipped,
    limb_clip,
    register,
)
from core.motion import Motion
from core.skeleton import NTU25


class NTUError(ValueError):
    """An NTU ``.skeleton`` file (or sample name, or list) does not follow the NTU layout."""


NTU_FPS = 30.0
NTU_JOINTS = 25
MAX_TRACK_BYTES = 256 << 20  # dense per-body tracks (frames, 25, 3) of one file, all bodies
MAX_COORDINATE_M = 1e4  # camera-space positions beyond this are corrupt (Kinect sees < 10 m)
BODY_INFO_FIELDS = (
    "bodyID", "clipedEdges", "handLeftConfidence", "handLeftState", "handRightConfidence",
    "handRightState", "isRestricted", "leanX", "leanY", "trackingState",
)  # fmt: skip
JOINT_FIELDS = (
    "x", "y", "z", "depthX", "depthY", "colorX", "colorY",
    "orientationW", "orientationX", "orientationY", "orientationZ", "trackingState",
)  # fmt: skip

# Name of the missing-skeleton list published with NTU RGB+D 120 (one sample name a line);
# NTU RGB+D 60's list is `NTU_RGBD_samples_with_missing_skeletons.txt`.
MISSING_SKELETONS_FILE = "NTU_RGBD120_samples_with_missing_skeletons.txt"

# --- the text parser ---------------------------------------------------------------------


@dataclass
class NTUBody:
    """One body ID's track through a file.

    Attributes:
        body_id: the ``bodyID`` field (kept as text: it is a 64-bit tracking ID).
        joints: ``(frames, 25, 3)`` float64 camera-space positions, ``NaN`` where the body
            was not detected (or all its joints were reported at the origin).
        detected: ``(frames,)`` bool.
    """

    body_id: str
    joints: np.ndarray
    detected: np.ndarray

    @property
    def num_detected(self) -> int:
        return int(self.detected.sum())

    @property
    def first_frame(self) -> int:
        hits = np.flatnonzero(self.detected)
        return int(hits[0]) if hits.size else self.detected.shape[0]


@dataclass
class NTUSequence:
    """A parsed ``.skeleton`` file: its frame count and one `NTUBody` per body ID, in order
    of first appearance."""

    source: str
    num_frames: int
    bodies: list[NTUBody]


class _Lines:
    """Non-blank lines with their 1-based numbers; errors name file and line."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.lines = text.split("\n")
        self.pos = 0
        self.last = 0

    def error(self, line: int, expected: str, found: str) -> NTUError:
        return NTUError(f"{self.source}: line {line}: expected {expected}, found {found}")

    def next(self, expected: str) -> tuple[list[str], int]:
        while self.pos < len(self.lines):
            raw = self.lines[self.pos]
            self.pos += 1
            fields = raw.split()
            if fields:
                self.last = self.pos
                return fields, self.pos
        raise NTUError(
            f"{self.source}: line {self.last + 1}: expected {expected}, found end of file"
        )

    def count(self, what: str) -> tuple[int, int]:
        fields, n = self.next(what)
        if len(fields) != 1:
            raise self.error(n, what, f"{len(fields)} values {_show(fields)}")
        try:
            value = int(fields[0])
        except ValueError:
            raise self.error(n, what, _show(fields)) from None
        if value < 0:
            raise self.error(n, what, f"{value}")
        return value, n

    def rest_is_blank(self) -> int | None:
        for i in range(self.pos, len(self.lines)):
            if self.lines[i].split():
                return i + 1
        return None


def _show(fields: list[str]) -> str:
    text = " ".join(fields)
    return repr(text if len(text) <= 60 else text[:57] + "...")


def _floats(fields: list[str], lines: _Lines, n: int, what: str) -> np.ndarray:
    try:
        values = np.array([float(f) for f in fields], dtype=np.float64)
    except ValueError:
        bad = next(f for f in fields if not _is_float(f))
        raise lines.error(n, f"{what} (numbers)", repr(bad[:40])) from None
    return values


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_skeleton_text(text: str, source: str = "<string>") -> NTUSequence:
    """Parse the text of one ``.skeleton`` file.

    Raises:
        NTUError: naming ``source``, the line number and what was expected there.
    """
    lines = _Lines(text, source)
    frames, _ = lines.count("the frame count (an integer ≥ 0)")
    tracks: dict[str, dict[int, np.ndarray]] = {}
    for f in range(frames):
        bodies, _ = lines.count(f"the body count of frame {f + 1} (an integer ≥ 0)")
        seen: dict[str, int] = {}
        for b in range(bodies):
            where = f"frame {f + 1}, body {b + 1}"
            info, n = lines.next(f"the 10-value body info line of {where}")
            if len(info) != len(BODY_INFO_FIELDS):
                raise lines.error(
                    n,
                    f"the 10-value body info line of {where} ({' '.join(BODY_INFO_FIELDS)})",
                    f"{len(info)} values {_show(info)}",
                )
            _floats(info[1:], lines, n, f"body info values of {where}")
            joints, n = lines.count(f"the joint count of {where}")
            if joints != NTU_JOINTS:
                raise lines.error(n, f"the joint count {NTU_JOINTS} of {where}", str(joints))
            xyz = np.empty((NTU_JOINTS, 3))
            for j in range(NTU_JOINTS):
                what = f"12 values for joint {j + 1} of {where} ({' '.join(JOINT_FIELDS)})"
                fields, n = lines.next(what)
                if len(fields) != len(JOINT_FIELDS):
                    raise lines.error(n, what, f"{len(fields)} values {_show(fields)}")
                values = _floats(fields, lines, n, f"joint values of {where}")
                if not (np.abs(values[:3]) <= MAX_COORDINATE_M).all():  # also rejects NaN
                    raise lines.error(n, f"finite x y z within ±{MAX_COORDINATE_M:g} m for "
                                      f"joint {j + 1} of {where}", _show(fields[:3]))  # fmt: skip
                xyz[j] = values[:3]
            # A body ID seen twice in one frame gets its own track ("ID#2").
            key = info[0]
            seen[key] = seen.get(key, 0) + 1
            if seen[key] > 1:
                key = f"{key}#{seen[key]}"
            tracks.setdefault(key, {})[f] = xyz
    extra = lines.rest_is_blank()
    if extra is not None:
        raise lines.error(extra, f"end of file after {frames} frames", "more text")
    if len(tracks) * frames * NTU_JOINTS * 3 * 8 > MAX_TRACK_BYTES:  # before allocating them
        raise NTUError(f"{source}: {len(tracks)} body IDs over {frames} frames would need "
                       f"more than {MAX_TRACK_BYTES >> 20} MiB of tracks; expected a few "
                       "bodies (a damaged file?)")  # fmt: skip
    bodies_out = []
    for key, per_frame in tracks.items():
        joints = np.full((frames, NTU_JOINTS, 3), np.nan)
        detected = np.zeros(frames, dtype=bool)
        for f, xyz in per_frame.items():
            if np.any(xyz != 0):  # Kinect reports undetected bodies as all-zero joints
                joints[f] = xyz
                detected[f] = True
        bodies_out.append(NTUBody(key, joints, detected))
    return NTUSequence(source, frames, bodies_out)


def read_skeleton(path: str | os.PathLike) -> NTUSequence:
    """Read one ``.skeleton`` file (`parse_skeleton_text` on its text)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise NTUError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise NTUError(f"{path}: is a folder, expected an NTU .skeleton file") from None
    except OSError as exc:
        raise NTUError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise NTUError(f"{path}: line {line}: expected ASCII text, found byte "
                       f"0x{raw[exc.start]:02x}") from None  # fmt: skip
    return parse_skeleton_text(text, str(path))


# --- bodies → persons ---------------------------------------------------------------------


def select_bodies(sequence: NTUSequence, persons: int) -> list[NTUBody]:
    """The ``persons`` bodies detected in the most frames (ties: earlier first appearance),
    returned in order of first appearance.

    Raises:
        NTUError: fewer bodies than ``persons`` were ever detected.
    """
    detected = [b for b in sequence.bodies if b.num_detected > 0]
    if len(detected) < persons:
        raise NTUError(
            f"{sequence.source}: expected at least {persons} detected "
            f"bod{'y' if persons == 1 else 'ies'}, found {len(detected)}"
        )
    ranked = sorted(detected, key=lambda b: (-b.num_detected, b.first_frame))[:persons]
    return sorted(ranked, key=lambda b: b.first_frame)


def fill_gaps(joints: np.ndarray, detected: np.ndarray) -> np.ndarray:
    """Fill undetected frames of ``(frames, J, 3)``.

    Each gap is interpolated linearly over its whole length, between the last detected
    frame before it and the first detected frame after it; frames before the first (after
    the last) detected frame hold that frame. Needs at least one detected frame.
    """
    frames = joints.shape[0]
    valid = np.flatnonzero(detected)
    if valid.size == 0:
        raise ValueError("fill_gaps: no detected frame to fill from")
    if valid.size == frames:
        return joints.copy()
    t = np.arange(frames, dtype=np.float64)
    flat = joints.reshape(frames, -1)
    out = np.empty_like(flat, dtype=np.float64)
    for c in range(flat.shape[1]):  # np.interp holds the end values outside the valid range
        out[:, c] = np.interp(t, valid.astype(np.float64), flat[valid, c])
    return out.reshape(joints.shape)


def gaussian_kernel(sigma: float, truncate: float = 4.0) -> np.ndarray:
    radius = max(int(truncate * sigma + 0.5), 1)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def gaussian_smooth(joints: np.ndarray, sigma: float, axis: int = 0) -> np.ndarray:
    """Gaussian smoothing along ``axis`` (kernel truncated at 4σ, edges replicated)."""
    if not sigma or sigma <= 0:
        return joints.copy()
    kernel = gaussian_kernel(sigma)
    radius = kernel.shape[0] // 2
    moved = np.moveaxis(np.asarray(joints, dtype=np.float64), axis, 0)
    padded = np.concatenate(
        [np.repeat(moved[:1], radius, 0), moved, np.repeat(moved[-1:], radius, 0)], axis=0
    )
    out = np.zeros_like(moved)
    for i, w in enumerate(kernel):
        out += w * padded[i : i + moved.shape[0]]
    return np.moveaxis(out, 0, axis)


def sequence_to_motion(
    sequence: NTUSequence,
    persons: int,
    smooth_sigma: float | None = 3.0,
    action: str | None = None,
) -> Motion:
    """Keep ``persons`` bodies, fill their gaps, optionally smooth: a `Motion` of NTU-25
    joints ``(persons, frames, 25, 3)`` in metres (Kinect camera space, Y up) at 30 fps."""
    if sequence.num_frames == 0:
        raise NTUError(f"{sequence.source}: expected at least one frame, found a frame count of 0")
    bodies = select_bodies(sequence, persons)
    tracks = []
    for body in bodies:
        filled = fill_gaps(body.joints, body.detected)
        if smooth_sigma:
            filled = gaussian_smooth(filled, smooth_sigma, axis=0)
        tracks.append(filled)
    joints = np.stack(tracks).astype(np.float32)
    return Motion(
        joints,
        NTU25,
        fps=NTU_FPS,
        action=action,
        metadata={
            "source": sequence.source,
            "body_ids": [b.body_id for b in bodies],
            "detected_frames": [b.num_detected for b in bodies],
        },
    )


# --- sample names, splits and subsets ------------------------------------------------------

_NAME = re.compile(r"S(\d{3})C(\d{3})P(\d{3})R(\d{3})A(\d{3})")


@dataclass(frozen=True)
class NTUSampleName:
    setup: int
    camera: int
    performer: int
    replication: int
    action: int

    def __str__(self) -> str:
        return (f"S{self.setup:03d}C{self.camera:03d}P{self.performer:03d}"
                f"R{self.replication:03d}A{self.action:03d}")  # fmt: skip


def parse_sample_name(name: str | os.PathLike) -> NTUSampleName:
    """``S001C002P003R002A013[.skeleton]`` → `NTUSampleName`."""
    stem = Path(name).name
    if stem.endswith(".skeleton"):
        stem = stem[: -len(".skeleton")]
    m = _NAME.fullmatch(stem)
    if not m:
        raise NTUError(f"{name}: expected a sample name SsssCcccPpppRrrrAaaa "
                       "(e.g. S001C002P003R002A013)")  # fmt: skip
    return NTUSampleName(*(int(g) for g in m.groups()))


def read_missing_list(path: str | os.PathLike) -> set[str]:
    """Sample names from a missing-skeleton list (`MISSING_SKELETONS_FILE`): one name a line,
    optional ``.skeleton`` suffix; blank lines and ``#`` comments are ignored."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise NTUError(f"{path}: cannot read the missing-skeleton list ({exc})") from None
    names = set()
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            names.add(str(parse_sample_name(line)))
        except NTUError:
            raise NTUError(
                f"{path}: line {n}: expected a sample name SsssCcccPpppRrrrAaaa, found {line[:40]!r}"
            ) from None
    return names


# Cross-subject training performers of NTU RGB+D 120 (its first 20 entries, the IDs up to
# 40, are NTU RGB+D 60's cross-subject training performers).
CROSS_SUBJECT_TRAIN = frozenset((
    1, 2, 4, 5, 8, 9, 13, 14, 15, 16, 17, 18, 19, 25, 27, 28, 31, 34, 35, 38, 45, 46, 47,
    49, 50, 52, 53, 54, 55, 56, 57, 58, 59, 70, 74, 78, 80, 81, 82, 83, 84, 85, 86, 89, 91,
    92, 93, 94, 95, 97, 98, 100, 103,
))  # fmt: skip
CROSS_VIEW_TRAIN_CAMERAS = frozenset((2, 3))
SPLIT_PROTOCOLS = ("xsub", "xset", "xview", "none")


def ntu_split(name: NTUSampleName, protocol: str) -> str:
    """``"train"`` or ``"test"`` for a sample under a protocol.

    * ``xsub``: cross-subject (NTU-120 protocol; performers in `CROSS_SUBJECT_TRAIN` train).
    * ``xset``: cross-setup (NTU-120 protocol; even setup IDs train, odd ones test).
    * ``xview``: cross-view (NTU-60 protocol; cameras 2 and 3 train, camera 1 tests).
    * ``none``: everything is ``"train"``.
    """
    if protocol == "xsub":
        return "train" if name.performer in CROSS_SUBJECT_TRAIN else "test"
    if protocol == "xset":
        return "train" if name.setup % 2 == 0 else "test"
    if protocol == "xview":
        return "train" if name.camera in CROSS_VIEW_TRAIN_CAMERAS else "test"
    if protocol == "none":
        return "train"
    raise ValueError(
        f"unknown NTU split {protocol!r}; expected one of {', '.join(SPLIT_PROTOCOLS)}"
    )


# Action names as published with NTU RGB+D 120 (A1 … A120).
NTU_ACTION_NAMES = (
    "drink water", "eat meal/snack", "brushing teeth", "brushing hair", "drop", "pickup",
    "throw", "sitting down", "standing up (from sitting position)", "clapping", "reading",
    "writing", "tear up paper", "wear jacket", "take off jacket", "wear a shoe",
    "take off a shoe", "wear on glasses", "take off glasses", "put on a hat/cap",
    "take off a hat/cap", "cheer up", "hand waving", "kicking something",
    "reach into pocket", "hopping (one foot jumping)", "jump up",
    "make a phone call/answer phone", "playing with phone/tablet", "typing on a keyboard",
    "pointing to something with finger", "taking a selfie", "check time (from watch)",
    "rub two hands together", "nod head/bow", "shake head", "wipe face", "salute",
    "put the palms together", "cross hands in front (say stop)", "sneeze/cough",
    "staggering", "falling", "touch head (headache)", "touch chest (stomachache/heart pain)",
    "touch back (backache)", "touch neck (neckache)", "nausea or vomiting condition",
    "use a fan (with hand or paper)/feeling warm", "punching/slapping other person",
    "kicking other person", "pushing other person", "pat on back of other person",
    "point finger at the other person", "hugging other person",
    "giving something to other person", "touch other person's pocket", "handshaking",
    "walking towards each other", "walking apart from each other", "put on headphone",
    "take off headphone", "shoot at the basket", "bounce ball", "tennis bat swing",
    "juggling table tennis balls", "hush (quite)", "flick hair", "thumb up", "thumb down",
    "make ok sign", "make victory sign", "staple book", "counting money", "cutting nails",
    "cutting paper (using scissors)", "snapping fingers", "open bottle", "sniff (smell)",
    "squat down", "toss a coin", "fold paper", "ball up paper", "play magic cube",
    "apply cream on face", "apply cream on hand back", "put on bag", "take off bag",
    "put something into a bag", "take something out of a bag", "open a box",
    "move heavy objects", "shake fist", "throw up cap/hat", "hands up (both hands)",
    "cross arms", "arm circles", "arm swings", "running on the spot",
    "butt kicks (kick backward)", "cross toe touch", "side kick", "yawn", "stretch oneself",
    "blow nose", "hit other person with something", "wield knife towards other person",
    "knock over other person (hit with body)", "grab other person's stuff",
    "shoot at other person with a gun", "step on foot", "high-five", "cheers and drink",
    "carry something with other person", "take a photo of other person",
    "follow other person", "whisper in other person's ear",
    "exchange things with other person", "support somebody with hand",
    "finger-guessing game (playing rock-paper-scissors)",
)  # fmt: skip


@dataclass(frozen=True)
class NTUSubset:
    """A class list: ``actions[i]`` is the NTU action ID of class index ``i``."""

    name: str
    persons: int
    actions: tuple[int, ...]

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(action_class_name(a) for a in self.actions)

    def label_of(self, action: int) -> int | None:
        try:
            return self.actions.index(action)
        except ValueError:
            return None


def action_class_name(action: int) -> str:
    return f"A{action:03d} {NTU_ACTION_NAMES[action - 1]}"


NTU_SUBSETS = {
    # NTU-1P: A1–A49 → classes 1–49, A61–A105 → 50–94 (0-based here: 0–93).
    "1p": NTUSubset("ntu120-1p", 1, tuple(range(1, 50)) + tuple(range(61, 106))),
    # NTU-2P: A50–A60 → 1–11, A106–A120 → 12–26 (0-based: 0–25).
    "2p": NTUSubset("ntu120-2p", 2, tuple(range(50, 61)) + tuple(range(106, 121))),
    # NTU-13 as used by Action2Motion (to be checked against its source; see docs/datasets.md).
    "ntu13": NTUSubset("ntu13", 1, (6, 7, 8, 9, 22, 23, 24, 38, 80, 93, 99, 100, 102)),
    "all": NTUSubset("ntu120", 1, tuple(range(1, 121))),
}


def load_ntu_sample(
    path: str | os.PathLike,
    persons: int,
    smooth_sigma: float | None = 3.0,
    action: str | None = None,
) -> Motion:
    """`read_skeleton` + `sequence_to_motion`."""
    return sequence_to_motion(read_skeleton(path), persons, smooth_sigma, action)


def ntu_files(folder: str | os.PathLike) -> list[Path]:
    """``*.skeleton`` files under a folder (recursively), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: folder not found")
    return sorted(folder.rglob("*.skeleton"), key=lambda p: (p.name, str(p)))


# --- the ntu120 data source ---------------------------------------------------------------


def ntu_adapter(source: Path, persons: int | None, split: str | None, *, subset: str | None = None,
                missing: str | None = None, smooth_sigma: float = 3.0, **_) -> Adapter:  # fmt: skip
    if subset is None:
        subset = {None: "1p", 1: "1p", 2: "2p"}.get(persons)
        if subset is None:
            raise PrepareError(f"ntu120: --persons must be 1 or 2, got {persons}")
    if subset not in NTU_SUBSETS:
        raise PrepareError(f"ntu120: --subset must be one of {', '.join(NTU_SUBSETS)}")
    chosen = NTU_SUBSETS[subset]
    persons = persons or chosen.persons
    protocol = split or "xsub"
    if protocol not in SPLIT_PROTOCOLS:
        raise PrepareError(
            f"ntu120: --split must be one of {', '.join(SPLIT_PROTOCOLS)}, got {protocol!r}"
        )
    if missing is None and (source / MISSING_SKELETONS_FILE).is_file():
        missing = str(source / MISSING_SKELETONS_FILE)
    missing_names = read_missing_list(missing) if missing else set()
    all_files = ntu_files(source)
    if not all_files:
        raise PrepareError(f"{source}: no .skeleton files found (searched recursively)")
    files = []
    for path in all_files:
        try:
            name = parse_sample_name(path)
        except NTUError:
            files.append((path, None))
            continue
        if chosen.label_of(name.action) is not None:
            files.append((path, name))

    def run(tick) -> Iterator[Clip | Skipped]:
        for path, name in files:
            tick(1)
            if name is None:
                yield Skipped(str(path), "file name is not an NTU sample name SsssCcccPpppRrrrAaaa")
                continue
            if str(name) in missing_names:
                yield Skipped(
                    str(path), f"listed in the missing-skeleton list {Path(missing).name}"
                )
                continue
            label = chosen.class_names[chosen.label_of(name.action)]
            try:
                motion = sequence_to_motion(read_skeleton(path), persons, smooth_sigma, label)
            except (ValueError, OSError) as exc:
                yield Skipped(str(path), str(exc))
                continue
            yield limb_clip(motion, str(name), ntu_split(name, protocol), label)

    return Adapter(
        dataset="ntu120", name=chosen.name if persons == chosen.persons else f"{chosen.name}-{persons}p",
        skeleton=NTU25, representation="limbs", persons=persons, fps=NTU_FPS,
        total=len(files), unit="file", run=run,
        source_files=lambda: [p for p, _ in files] + ([Path(missing)] if missing else []),
        class_names=chosen.class_names,
        options={"subset": subset, "split": protocol, "smooth_sigma": smooth_sigma,
                 "missing_list": missing, "actions": list(chosen.actions)},
    )  # fmt: skip


register(
    DataSource(
        name="ntu120",
        description="NTU RGB+D 120 raw .skeleton files (Kinect v2, NTU-25 joints, 30 fps)",
        options=(
            Option(
                "subset",
                choices=tuple(NTU_SUBSETS),
                help="class subset (default: 1p for --persons 1, 2p for --persons 2)",
            ),  # fmt: skip
            Option(
                "missing",
                metavar="FILE",
                help="missing-skeleton list (default: NTU_RGBD120_samples_with_missing_"
                "skeletons.txt in the source folder, if present)",
            ),  # fmt: skip
            Option(
                "smooth_sigma",
                float,
                3.0,
                help="Gaussian smoothing along time in frames (0: none; default 3)",
            ),  # fmt: skip
        ),
        adapter=ntu_adapter,
        persons_help="1 or 2 (subset 1p / 2p)",
        split_help=f"{', '.join(SPLIT_PROTOCOLS)} (default xsub)",
    )
)
