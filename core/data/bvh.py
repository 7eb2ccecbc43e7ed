"""BVH motion-capture files → `Motion`.

Reading happens in two steps:

* `read_bvh` / `parse_bvh_text` parse a file into a `BVHData` (hierarchy, channels, frame
  time and the raw ``(frames, channels)`` motion array). Any error raises `BVHError`, whose
  message names the file, the line and what was expected there.
* `bvh_positions` runs forward kinematics: joint positions in file units.

`load_bvh` (one file, one person) and `load_bvh_take` (several files of one take that share
one world frame, one person per file) turn those into a `Motion` in metres, Y up, with
optional resampling. `load_bvh_folder` imports a folder of labelled clips and skips bad
files with their reason.

Conventions and policies
------------------------
* Hierarchy: exactly one ``ROOT``. A file with several ``ROOT`` blocks raises `BVHError`
  (a `Motion` skeleton has one root; split such files per root first).
* Channels: any subset and order of ``X/Y/Zposition`` and ``X/Y/Zrotation`` per joint
  (names are case-insensitive, duplicates are an error). Position channels, on any joint,
  replace the matching component of the joint's ``OFFSET``; the other components keep the
  offset. Rotation channels compose in the listed order as intrinsic rotations:
  ``CHANNELS 3 Zrotation Xrotation Yrotation`` gives ``R = Rz(z) @ Rx(x) @ Ry(y)``, angles in
  degrees. A joint's position is ``parent_pos + parent_world_R @ translation`` and its
  world rotation ``parent_world_R @ R``.
* Motion data: one frame per line with exactly one value per channel. Frames wrapped over
  several lines are accepted when the total number of values is right. Fewer values than
  ``Frames:`` promises (a truncated file), extra data, non-numbers or non-finite values
  raise `BVHError` with the line number.
* End Sites are parsed as extra nodes named ``<parent>_End``; `load_bvh` drops them unless
  ``keep_end_sites=True``.
* Static root: with ``drop_static_root=True`` (default), where the root leads through a
  chain of single-child nodes to a joint with several child joints (a pelvis), the top of
  that chain whose rotation channels never change over a clip of two or more frames is
  removed; the first remaining node becomes joint 0. Such a root is a trajectory or
  reference node, not a body joint: its translation, if any, is already in its
  descendants' world positions. A skeleton without such a branching joint is never cut. This drops Bandai-Namco's ``joint_Root`` (at the origin
  in most clips, but carrying part of the trajectory along Z in four short ds1 clips).
  Joint positions are computed before the drop, so they are unchanged.
* Units (metres per file unit): ``unit_scale`` if given; otherwise inferred from the
  figure's height, the largest extent along the up axis of all joints and end sites over
  all frames (file units). Of the candidates metres (1), centimetres (0.01), millimetres
  (0.001), inches (0.0254) and CMU units (0.056444), the one that brings that height
  closest to 1.65 m (a standing adult, head end to toes) on a log scale wins. That rule
  assumes a human that stands up at some point in the clip; pass ``unit_scale`` for other
  rigs or clips.
* Up axis: ``up_axis="y"`` (default, BVH's usual convention) or ``"z"`` (converted to Y up
  by ``(x, y, z) → (x, z, -y)``).
* Resampling to ``fps``: linear interpolation of joint positions at times ``k / fps`` that
  lie within the clip (the last frame is kept only where it falls on that grid).
* Joint order: depth-first file order (the root first). If the joint names and parent
  relations are those of a built-in skeleton (NTU-25, SMPL-24), the joints are reordered
  to it and the built-in `Skeleton` is used, so exported built-in clips load back as such.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.motion import Motion
from core.skeleton import BUILTIN_SKELETONS, Skeleton


class BVHError(ValueError):
    """A BVH file is unreadable or does not follow the BVH layout."""


CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}

# Metres per file unit that `infer_unit_scale` chooses from.
UNIT_CANDIDATES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu": 0.056444,
}
TYPICAL_HEIGHT_M = 1.65


@dataclass
class BVHData:
    """A parsed BVH file. Nodes are in depth-first file order; node 0 is the root.

    Attributes:
        source: the file name (or ``"<string>"``), used in messages.
        names: one name per node (End Sites are named ``<parent>_End``).
        parents: parent node index, ``-1`` for the root.
        offsets: ``(N, 3)`` float64 ``OFFSET`` per node, file units.
        channels: canonical channel names per node (``()`` for End Sites).
        channel_start: column of each node's first channel in `motion`.
        is_end_site: whether each node is an End Site.
        frame_time: seconds per frame.
        motion: ``(frames, channels)`` float64 channel values.
    """

    source: str
    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    channel_start: list[int]
    is_end_site: list[bool]
    frame_time: float
    motion: np.ndarray

    @property
    def num_frames(self) -> int:
        return self.motion.shape[0]

    @property
    def num_channels(self) -> int:
        return self.motion.shape[1]

    @property
    def fps(self) -> float:
        """``1 / frame_time``, rounded to a whole number within 0.01 % (files print the frame
        time with a few digits: ``0.0333333`` is 30 fps)."""
        fps = 1.0 / self.frame_time
        whole = round(fps)
        return float(whole) if whole > 0 and abs(fps - whole) <= 1e-4 * fps else fps

    @property
    def joint_indices(self) -> list[int]:
        """Nodes that are joints (not End Sites)."""
        return [i for i, e in enumerate(self.is_end_site) if not e]

    def children(self, node: int) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p == node]

    def node_motion(self, node: int) -> np.ndarray:
        """``(frames, len(channels[node]))`` channel values of one node."""
        s = self.channel_start[node]
        return self.motion[:, s : s + len(self.channels[node])]


# --- parsing ----------------------------------------------------------------------------


class _Tokens:
    """Header tokens with their line numbers and a cursor."""

    def __init__(self, source: str, lines: list[str], end_word: str = "end of file"):
        first_line = 1
        self.source = source
        self.end_word = end_word
        self.items: list[tuple[str, int]] = []
        for n, line in enumerate(lines, start=first_line):
            self.items.extend((tok, n) for tok in line.split())
        self.pos = 0
        self.last_line = first_line  # where "found end of header" is reported
        for n in range(len(lines) - 1, -1, -1):
            if lines[n].strip():
                self.last_line = first_line + n
                break
        if end_word == "MOTION":
            self.last_line = first_line + max(len(lines) - 1, 0)  # the MOTION line itself

    def error(self, expected: str, found: tuple[str, int] | None = None) -> BVHError:
        if found is None:
            found = self.peek()
        if found is None:
            return BVHError(
                f"{self.source}: line {self.last_line}: expected {expected}, found {self.end_word}"
            )
        tok, line = found
        return BVHError(f"{self.source}: line {line}: expected {expected}, found {tok[:40]!r}")

    def peek(self) -> tuple[str, int] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self, expected: str) -> tuple[str, int]:
        item = self.peek()
        if item is None:
            raise self.error(expected)
        self.pos += 1
        return item

    def keyword(self, word: str) -> int:
        item = self.next(word)
        if item[0].upper() != word.upper():
            raise self.error(word, item)
        return item[1]

    def number(self, what: str) -> float:
        item = self.next(what)
        try:
            value = float(item[0])
        except ValueError:
            raise self.error(what, item) from None
        if not math.isfinite(value):
            raise self.error(f"a finite {what}", item)
        return value

    def rest_of_line(self, line: int) -> list[str]:
        out = []
        while (item := self.peek()) is not None and item[1] == line:
            out.append(item[0])
            self.pos += 1
        return out


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise BVHError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise BVHError(f"{path}: is a folder, expected a BVH file") from None
    except OSError as exc:
        raise BVHError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def read_bvh(path: str | os.PathLike) -> BVHData:
    """Parse a BVH file (see the module notes for the accepted layout)."""
    path = Path(path)
    return parse_bvh_text(_read_text(path), source=str(path))


def parse_bvh_text(text: str, source: str = "<string>") -> BVHData:
    """Parse BVH text; ``source`` names the file in error messages."""
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if text.startswith("\ufeff"):
        text = text[1:]
    match = re.search(r"^[ \t\f\v]*MOTION\b", text, re.MULTILINE | re.IGNORECASE)
    header_text = text[: match.start()] if match else text
    header_lines = header_text.split("\n")
    toks = _Tokens(source, header_lines, end_word="MOTION" if match else "end of file")
    nodes = _parse_hierarchy(toks)
    if match is None:
        raise BVHError(f"{source}: line {toks.last_line}: expected MOTION, found end of file")
    extra = toks.peek()
    if extra is not None:
        if extra[0].upper() == "ROOT":
            raise toks.error("MOTION (files with several ROOT hierarchies are not supported)")
        raise toks.error("MOTION")
    motion_line = text.count("\n", 0, match.start()) + 1
    names, parents, offsets, channels, is_end = nodes
    starts, total = [], 0
    for ch in channels:
        starts.append(total)
        total += len(ch)
    frames, frame_time, data = _parse_motion(source, text, match.end(), motion_line, total)
    return BVHData(
        source=source,
        names=names,
        parents=parents,
        offsets=np.array(offsets, dtype=np.float64).reshape(-1, 3),
        channels=channels,
        channel_start=starts,
        is_end_site=is_end,
        frame_time=frame_time,
        motion=data,
    )


def _parse_hierarchy(toks: _Tokens):
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []
    channels: list[tuple[str, ...]] = []
    is_end: list[bool] = []
    seen: dict[str, int] = {}

    toks.keyword("HIERARCHY")
    item = toks.next("ROOT")
    if item[0].upper() != "ROOT":
        raise toks.error("ROOT", item)

    def new_node(name: str, parent: int, end: bool, line: int) -> int:
        if name in seen:
            raise BVHError(
                f"{toks.source}: line {line}: expected a unique joint name, found {name!r} again "
                f"(first on line {seen[name]})"
            )
        seen[name] = line
        names.append(name)
        parents.append(parent)
        offsets.append((0.0, 0.0, 0.0))
        channels.append(())
        is_end.append(end)
        return len(names) - 1

    def joint_name(keyword_line: int, keyword: str) -> str:
        words = toks.rest_of_line(keyword_line)
        if words and words[-1] == "{":
            words.pop()
            toks.pos -= 1  # leave the brace for the block
        if not words:
            raise BVHError(
                f"{toks.source}: line {keyword_line}: expected a joint name after {keyword}"
            )
        return " ".join(words)

    def open_brace() -> None:
        item = toks.next("{")
        if item[0] != "{":
            raise toks.error("{", item)

    stack: list[tuple[int, bool, bool]] = []  # (node, has offset, has channels)
    root = new_node(joint_name(item[1], "ROOT"), -1, False, item[1])
    open_brace()
    stack.append((root, False, False))
    while stack:
        node, has_offset, has_channels = stack[-1]
        item = toks.next("OFFSET, CHANNELS, JOINT, End Site or }")
        word = item[0].upper()
        if word == "OFFSET":
            if has_offset:
                raise toks.error("one OFFSET per joint", item)
            offsets[node] = (
                toks.number("OFFSET x"),
                toks.number("OFFSET y"),
                toks.number("OFFSET z"),
            )
            stack[-1] = (node, True, has_channels)
        elif word == "CHANNELS":
            if has_channels:
                raise toks.error("one CHANNELS line per joint", item)
            count_item = toks.next("a channel count")
            try:
                count = int(count_item[0])
            except ValueError:
                raise toks.error("a channel count (an integer 0-6)", count_item) from None
            if not 0 <= count <= 6:
                raise toks.error("a channel count (an integer 0-6)", count_item)
            chans = []
            for _ in range(count):
                ch_item = toks.next("a channel name")
                canonical = _CHANNEL_LOOKUP.get(ch_item[0].lower())
                if canonical is None:
                    raise toks.error(
                        f"a channel name ({', '.join(CHANNEL_NAMES)}; CHANNELS {count} "
                        "promises that many)",
                        ch_item,
                    )
                if canonical in chans:
                    raise toks.error(f"each channel once (a second {canonical})", ch_item)
                chans.append(canonical)
            channels[node] = tuple(chans)
            stack[-1] = (node, has_offset, True)
        elif word == "JOINT":
            if not has_offset:
                raise toks.error("OFFSET before the first child", item)
            child = new_node(joint_name(item[1], "JOINT"), node, False, item[1])
            open_brace()
            stack.append((child, False, False))
        elif word == "END":
            site = toks.next("Site")
            if site[0].upper() != "SITE":
                raise toks.error("Site (End Site)", site)
            base = f"{names[node]}_End"
            name, k = base, 1
            while name in seen:
                k += 1
                name = f"{base}{k}"
            end = new_node(name, node, True, item[1])
            open_brace()
            toks.keyword("OFFSET")
            offsets[end] = (
                toks.number("OFFSET x"),
                toks.number("OFFSET y"),
                toks.number("OFFSET z"),
            )
            close = toks.next("}")
            if close[0] != "}":
                raise toks.error("} (an End Site holds only an OFFSET)", close)
        elif word == "}":
            if not has_offset:
                raise toks.error(f"OFFSET in joint {names[node]!r}", item)
            stack.pop()
        else:
            raise toks.error("OFFSET, CHANNELS, JOINT, End Site or }", item)
    return names, parents, offsets, channels, is_end


_FRAMES_RE = re.compile(r"[ \t\f\v]*Frames[ \t\f\v]*:[ \t\f\v]*(\S*)[ \t\f\v]*$", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(
    r"[ \t\f\v]*Frame[ \t\f\v]+Time[ \t\f\v]*:[ \t\f\v]*(\S*)[ \t\f\v]*$", re.IGNORECASE
)


def _parse_motion(source: str, text: str, pos: int, line: int, channels: int):
    """Parse from just after the MOTION keyword: Frames, Frame Time, then the data."""

    def next_line(p: int, n: int) -> tuple[str, int, int]:
        """The next non-blank line at or after position p: (text, line number, end pos)."""
        while True:
            if p > len(text):
                return "", n, p
            end = text.find("\n", p)
            if end < 0:
                end = len(text)
            s = text[p:end]
            if s.strip() or end == len(text):
                return s, n, end + 1
            p, n = end + 1, n + 1

    rest_end = text.find("\n", pos)
    rest = text[pos : rest_end if rest_end >= 0 else len(text)]
    if rest.strip():
        raise BVHError(f"{source}: line {line}: expected nothing after MOTION, found "
                       f"{rest.strip()[:40]!r}")  # fmt: skip
    p = len(text) + 1 if rest_end < 0 else rest_end + 1

    def header_value(p: int, n: int, pattern, label: str, slot: str, parse, valid, expected):
        """Parse one ``Label: value`` line; returns (value, line number, end position)."""
        s, n, p = next_line(p, n)
        m = pattern.match(s)
        if not m:
            found = repr(s.strip()[:40]) if s.strip() else "end of file"
            raise BVHError(f"{source}: line {n}: expected '{label} <{slot}>', found {found}")
        try:
            value = parse(m.group(1))
        except ValueError:
            value = None
        if value is None or not valid(value):
            raise BVHError(f"{source}: line {n}: expected {expected} after '{label}', found "
                           f"{m.group(1)[:40]!r}")  # fmt: skip
        return value, n, p

    frames, n, p = header_value(p, line + 1, _FRAMES_RE, "Frames:", "count", int, lambda v: v >= 0,
                                "a frame count (integer ≥ 0)")  # fmt: skip
    frame_time, n, p = header_value(p, n + 1, _FRAME_TIME_RE, "Frame Time:", "seconds", float,
                                    lambda v: math.isfinite(v) and v > 0,
                                    "a positive frame time in seconds")  # fmt: skip
    data_line = n + 1
    data = text[p:] if p <= len(text) else ""
    return frames, frame_time, _parse_data(source, data, data_line, frames, channels)


def _parse_data(source: str, data: str, first_line: int, frames: int, channels: int) -> np.ndarray:
    expected = frames * channels
    if not data.strip():
        if expected == 0:
            return np.zeros((frames, channels))
        raise BVHError(
            f"{source}: line {first_line}: expected {frames} frames of {channels} channel "
            "values, found no motion data (truncated file?)"
        )
    if channels > 0:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                array = np.loadtxt(io.StringIO(data), dtype=np.float64, ndmin=2, comments=None)
        except (ValueError, OverflowError, TypeError):
            array = None
        if array is not None and array.shape == (frames, channels) and np.isfinite(array).all():
            return array
    return _parse_data_slowly(source, data, first_line, frames, channels)


def _parse_data_slowly(source: str, data: str, first_line: int, frames: int, channels: int):
    """Locate the problem in motion data the fast path refused (or accept wrapped frames)."""
    rows: list[tuple[int, list[float]]] = []
    for n, line in enumerate(data.split("\n"), start=first_line):
        toks = line.split()
        if not toks:
            continue
        values = []
        for tok in toks:
            try:
                v = float(tok)
            except ValueError:
                raise BVHError(
                    f"{source}: line {n}: expected a number (motion data), found {tok[:40]!r}"
                ) from None
            if not math.isfinite(v):
                raise BVHError(f"{source}: line {n}: expected a finite number, found {tok[:40]!r}")
            values.append(v)
        rows.append((n, values))
    total = sum(len(v) for _, v in rows)
    if total == frames * channels and channels > 0:  # frames wrapped over several lines
        flat = np.fromiter((x for _, v in rows for x in v), dtype=np.float64, count=total)
        return flat.reshape(frames, channels)
    if channels == 0:
        raise BVHError(f"{source}: line {rows[0][0]}: expected no motion data (no joint has "
                       "channels), found numbers")  # fmt: skip
    for k, (n, values) in enumerate(rows):
        if k >= frames:
            raise BVHError(
                f"{source}: line {n}: expected end of file after {frames} frames "
                f"('Frames: {frames}'), found more motion data"
            )
        if len(values) != channels:
            hint = " (truncated file?)" if k == len(rows) - 1 and len(values) < channels else ""
            raise BVHError(
                f"{source}: line {n}: expected {channels} channel values for frame {k + 1}, "
                f"found {len(values)}{hint}"
            )
    last = rows[-1][0] if rows else first_line - 1
    raise BVHError(
        f"{source}: line {last + 1}: expected {frames} frames ('Frames: {frames}'), found only "
        f"{len(rows)} (truncated file?)"
    )


# --- rotations and forward kinematics ---------------------------------------------------


def axis_rotation(axis: str, radians: np.ndarray) -> np.ndarray:
    """Rotation matrices about one coordinate axis, ``(...,)`` angles → ``(..., 3, 3)``."""
    radians = np.asarray(radians, dtype=np.float64)
    c, s = np.cos(radians), np.sin(radians)
    out = np.zeros(radians.shape + (3, 3))
    i = _AXIS_INDEX[axis.upper()]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(degrees: np.ndarray, order: str) -> np.ndarray:
    """BVH Euler angles → matrices: ``R = R_order[0] @ R_order[1] @ ...`` (intrinsic).

    Args:
        degrees: ``(..., len(order))`` angles in degrees, in the order of ``order``.
        order: axis letters, e.g. ``"ZXY"``.
    """
    degrees = np.asarray(degrees, dtype=np.float64)
    rad = np.radians(degrees)
    out = None
    for n, axis in enumerate(order):
        r = axis_rotation(axis, rad[..., n])
        out = r if out is None else out @ r
    if out is None:
        return np.broadcast_to(np.eye(3), degrees.shape[:-1] + (3, 3)).copy()
    return out


def matrix_to_euler(matrix: np.ndarray, order: str) -> np.ndarray:
    """Inverse of `euler_to_matrix` for three distinct axes; ``(..., 3, 3)`` → degrees.

    The middle angle lies in [-90°, 90°]; in gimbal lock the last angle is set to 0.
    """
    if len(order) != 3 or sorted(order.upper()) != ["X", "Y", "Z"]:
        raise ValueError(f"rotation order must be a permutation of XYZ, got {order!r}")
    m = np.asarray(matrix, dtype=np.float64)
    i, j, k = (_AXIS_INDEX[a] for a in order.upper())
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = np.clip(sign * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    locked = np.abs(sb) > 1.0 - 1e-10
    if np.any(locked):
        # R = R_i(a) R_j(b) with c = 0: R_i(a) = R R_j(b)^T.
        ri = m[locked] @ np.swapaxes(axis_rotation(order[1], b[locked]), -1, -2)
        jj, kk = (i + 1) % 3, (i + 2) % 3
        a[locked] = np.arctan2(ri[..., kk, jj], ri[..., jj, jj])
        c[locked] = 0.0
    return np.degrees(np.stack([a, b, c], axis=-1))


def bvh_positions(bvh: BVHData, nodes: Sequence[int] | None = None) -> np.ndarray:
    """Forward kinematics: ``(frames, len(nodes), 3)`` positions in file units.

    Args:
        nodes: which nodes to return (default: all, End Sites included).
    """
    with np.errstate(all="ignore"):  # huge (finite) values overflow to inf: callers check
        return _positions(bvh, nodes)


def _positions(bvh: BVHData, nodes: Sequence[int] | None) -> np.ndarray:
    frames = bvh.num_frames
    n = len(bvh.names)
    needed_rot = [False] * n
    for p in bvh.parents:
        if p >= 0:
            needed_rot[p] = True
    world_rot: list[np.ndarray | None] = [None] * n
    world_pos: list[np.ndarray] = [np.empty(0)] * n
    for j in range(n):  # depth-first order: parents come first
        chans = bvh.channels[j]
        values = bvh.node_motion(j)
        translation: np.ndarray = bvh.offsets[j]
        if any(c.endswith("position") for c in chans):
            translation = np.repeat(bvh.offsets[j][None], frames, axis=0)
        rot_cols, rot_axes = [], ""
        for col, c in enumerate(chans):
            if c.endswith("position"):
                translation[:, _AXIS_INDEX[c[0]]] = values[:, col]
            else:
                rot_cols.append(col)
                rot_axes += c[0]
        p = bvh.parents[j]
        if p < 0:
            pos = np.broadcast_to(translation, (frames, 3)).astype(np.float64, copy=True)
            parent_rot = None
        else:
            parent_rot = world_rot[p]
            if parent_rot is None:
                pos = world_pos[p] + translation
            elif translation.ndim == 1:
                pos = world_pos[p] + parent_rot @ translation
            else:
                pos = world_pos[p] + np.einsum("tij,tj->ti", parent_rot, translation)
        world_pos[j] = pos
        if needed_rot[j]:
            if rot_axes:
                local = euler_to_matrix(values[:, rot_cols], rot_axes)
                world_rot[j] = local if parent_rot is None else parent_rot @ local
            else:
                world_rot[j] = parent_rot
    selected = range(n) if nodes is None else nodes
    if len(selected) == 0:
        return np.zeros((frames, 0, 3))
    return np.stack([world_pos[j] for j in selected], axis=1)


# --- units, axes, resampling ------------------------------------------------------------


def figure_height(positions: np.ndarray, up: int = 1) -> float:
    """Largest extent along axis ``up`` over frames of ``(..., frames, joints, 3)``."""
    if positions.size == 0:
        return 0.0
    coord = positions[..., up]
    return float((coord.max(axis=-1) - coord.min(axis=-1)).max())


def infer_unit_scale(height: float, source: str = "<string>") -> float:
    """Metres per file unit from a figure height in file units (see the module notes)."""
    if not (math.isfinite(height) and height > 0):
        raise BVHError(
            f"{source}: cannot infer the file's units (the figure has no height along the up "
            "axis); pass unit_scale (metres per file unit)"
        )
    return min(UNIT_CANDIDATES.values(), key=lambda s: abs(math.log(height * s / TYPICAL_HEIGHT_M)))


def _to_y_up(positions: np.ndarray, up_axis: str) -> np.ndarray:
    up = up_axis.lower()
    if up == "y":
        return positions
    if up == "z":
        return np.stack([positions[..., 0], positions[..., 2], -positions[..., 1]], axis=-1)
    raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")


def resample_positions(joints: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Linear interpolation along the frame axis (-3) of ``(..., frames, J, 3)``.

    Output frame k samples time ``k / dst_fps``; frames run while that time lies within the
    clip, ``(frames - 1) / src_fps``.
    """
    if not (math.isfinite(dst_fps) and dst_fps > 0):
        raise ValueError(f"fps must be a positive number, got {dst_fps!r}")
    frames = joints.shape[-3]
    if frames == 0 or abs(src_fps - dst_fps) <= 1e-9 * dst_fps:
        return joints
    count = int(math.floor((frames - 1) * dst_fps / src_fps + 1e-9)) + 1
    src = np.arange(count) * (src_fps / dst_fps)
    i0 = np.clip(np.floor(src).astype(np.int64), 0, frames - 1)
    i1 = np.minimum(i0 + 1, frames - 1)
    w = (src - i0)[:, None, None]
    a = np.take(joints, i0, axis=-3)
    b = np.take(joints, i1, axis=-3)
    return a + (b - a) * w


def resample_motion(motion: Motion, fps: float) -> Motion:
    """A copy of ``motion`` at ``fps`` (linear interpolation of joint positions)."""
    joints = resample_positions(motion.joints.astype(np.float64), motion.fps, fps)
    return Motion(
        joints=joints,
        skeleton=motion.skeleton,
        fps=float(fps),
        action=motion.action,
        seed=motion.seed,
        metadata={**motion.metadata, "resampled_from_fps": motion.fps},
    )


# --- BVH → Motion -----------------------------------------------------------------------


def _kept_nodes(bvh: BVHData, keep_end_sites: bool, drop_static_root: bool) -> list[int]:
    """Node indices that become joints, root first (after dropping static roots)."""
    root = 0
    dropped: set[int] = set()
    if drop_static_root and bvh.num_frames >= 2:
        chain, node = [], 0
        while True:  # the single-child chain down to the first joint with several children
            kids = bvh.children(node)
            joints = [c for c in kids if not bvh.is_end_site[c]]
            if len(joints) != 1 or len(kids) != 1:
                break
            chain.append(node)
            node = joints[0]
        if len(joints) >= 2:
            for j in chain:  # drop the non-rotating top of that chain
                rot = [k for k, c in enumerate(bvh.channels[j]) if c.endswith("rotation")]
                values = bvh.node_motion(j)[:, rot]
                if values.size and not np.all(values == values[:1]):
                    break
                dropped.add(j)
                root = bvh.children(j)[0]
    under = [False] * len(bvh.names)  # depth-first order: a parent precedes its children
    for j, p in enumerate(bvh.parents):
        under[j] = j == root or (p >= 0 and under[p])
    return [
        j for j in range(len(bvh.names)) if under[j] and (keep_end_sites or not bvh.is_end_site[j])
    ]


def _skeleton_for(name: str, bvh: BVHData, kept: list[int]) -> tuple[Skeleton, list[int]]:
    """The skeleton of the kept nodes, and the node index for each of its joints."""
    names = [bvh.names[j] for j in kept]
    parent_names = [None if i == 0 else bvh.names[bvh.parents[j]] for i, j in enumerate(kept)]
    pairs = dict(zip(names, parent_names, strict=True))
    for builtin in BUILTIN_SKELETONS.values():
        if set(builtin.joint_names) != set(names):
            continue
        ok = all(
            pairs[n] == (None if p < 0 else builtin.joint_names[p])
            for n, p in zip(builtin.joint_names, builtin.parents, strict=True)
        )
        if ok:
            node_of = {bvh.names[j]: j for j in kept}
            return builtin, [node_of[n] for n in builtin.joint_names]
    try:
        skeleton = Skeleton.from_hierarchy(name, list(zip(names, parent_names, strict=True)))
    except ValueError as exc:
        raise BVHError(f"{bvh.source}: {exc}") from None
    return skeleton, kept


@dataclass
class _Loaded:
    skeleton: Skeleton
    positions: np.ndarray  # (T, J, 3) file units, Y up
    height: float  # file units
    fps: float
    dropped: list[str]


def _load_one(path, up_axis: str, keep_end_sites: bool, drop_static_root: bool) -> _Loaded:
    bvh = read_bvh(path)
    if bvh.num_frames == 0:
        raise BVHError(f"{bvh.source}: expected at least one frame of motion, found 'Frames: 0'")
    kept = _kept_nodes(bvh, keep_end_sites, drop_static_root)
    skeleton, nodes = _skeleton_for(Path(path).stem, bvh, kept)
    everything = _to_y_up(bvh_positions(bvh), up_axis)
    if not np.isfinite(everything).all():
        raise BVHError(f"{bvh.source}: joint positions overflow (offsets or channel values too "
                       "large)")  # fmt: skip
    height = figure_height(everything[:, _kept_nodes(bvh, True, drop_static_root)])
    positions = everything[:, nodes]
    roots = [j for j in range(len(bvh.names)) if j not in kept and not bvh.is_end_site[j]]
    return _Loaded(skeleton, positions, height, bvh.fps, [bvh.names[j] for j in roots])


def load_bvh(
    path: str | os.PathLike,
    fps: float | None = None,
    unit_scale: float | None = None,
    *,
    up_axis: str = "y",
    keep_end_sites: bool = False,
    drop_static_root: bool = True,
    action: str | None = None,
) -> Motion:
    """One BVH file → a one-person `Motion` (metres, Y up).

    Args:
        fps: resample to this frame rate (default: the file's, ``1 / Frame Time``).
        unit_scale: metres per file unit; inferred from the figure's height when ``None``.
        up_axis: the file's up axis, ``"y"`` or ``"z"``.
        keep_end_sites: keep End Sites as joints (``<parent>_End``).
        drop_static_root: drop a non-rotating single-child root (see the module notes).
        action: label stored on the motion.
    Raises:
        BVHError: unreadable or malformed file, no frames, units that cannot be inferred.
    """
    return load_bvh_take(
        [path],
        fps=fps,
        unit_scale=unit_scale,
        up_axis=up_axis,
        keep_end_sites=keep_end_sites,
        drop_static_root=drop_static_root,
        action=action,
    )


def load_bvh_take(
    paths: Sequence[str | os.PathLike],
    fps: float | None = None,
    unit_scale: float | None = None,
    *,
    up_axis: str = "y",
    keep_end_sites: bool = False,
    drop_static_root: bool = True,
    action: str | None = None,
) -> Motion:
    """Several BVH files of one take (one performer each, one shared world frame) → a
    multi-person `Motion`, persons in the order of ``paths``.

    All files must have the same joint names and hierarchy (bone lengths may differ) and
    the same frame rate unless ``fps`` resamples them; longer files are cut to the shortest.
    Inferred units use the mean figure height over the files, so all share one scale.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise BVHError("load_bvh_take: expected at least one BVH file, got none")
    if unit_scale is not None and not (math.isfinite(unit_scale) and unit_scale > 0):
        raise BVHError(f"unit_scale must be a positive number (metres per unit), got {unit_scale}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise BVHError(f"fps must be a positive number, got {fps}")
    loaded = [_load_one(p, up_axis, keep_end_sites, drop_static_root) for p in paths]
    first = loaded[0]
    for path, other in zip(paths[1:], loaded[1:], strict=True):
        a, b = first.skeleton, other.skeleton
        if a.joint_names != b.joint_names or a.parents != b.parents:
            diff = _first_difference(a, b)
            raise BVHError(
                f"{path}: expected the same skeleton as {paths[0]} (one take), but {diff}"
            )
        if fps is None and abs(other.fps - first.fps) > 1e-6 * first.fps:
            raise BVHError(
                f"{path}: expected the frame rate of {paths[0]} ({first.fps:g} fps), found "
                f"{other.fps:g} fps; pass fps to resample both"
            )
    inferred = unit_scale is None
    if inferred:
        heights = [x.height for x in loaded]
        unit_scale = infer_unit_scale(float(np.mean(heights)), str(paths[0]))
    target_fps = first.fps if fps is None else float(fps)
    persons = [resample_positions(x.positions, x.fps, target_fps) for x in loaded]
    frames = min(p.shape[0] for p in persons)
    with np.errstate(all="ignore"):
        joints = (np.stack([p[:frames] for p in persons]) * unit_scale).astype(np.float32)
    if not np.isfinite(joints).all():
        raise BVHError(f"{paths[0]}: joint positions do not fit float32 metres (values too "
                       "large for the unit scale)")  # fmt: skip
    skeleton = first.skeleton
    if len(paths) > 1 and skeleton.name == paths[0].stem:
        skeleton = Skeleton(
            "+".join(p.stem for p in paths),
            skeleton.joint_names,
            skeleton.parents,
            skeleton.left_joints,
            skeleton.right_joints,
        )
    metadata = {
        "source": str(paths[0]) if len(paths) == 1 else [str(p) for p in paths],
        "format": "bvh",
        "unit_scale": unit_scale,
        "unit_inferred": inferred,
        "source_fps": first.fps,
    }
    if first.dropped:
        metadata["dropped_static_joints"] = first.dropped
    if len(paths) > 1:
        metadata["source_frames"] = [p.shape[0] for p in persons]
    return Motion(joints, skeleton, fps=target_fps, action=action, metadata=metadata)


def _first_difference(a: Skeleton, b: Skeleton) -> str:
    if a.num_joints != b.num_joints:
        return f"it has {b.num_joints} joints instead of {a.num_joints}"
    for i in range(a.num_joints):
        if a.joint_names[i] != b.joint_names[i]:
            return f"joint {i} is {b.joint_names[i]!r} instead of {a.joint_names[i]!r}"
        if a.parents[i] != b.parents[i]:
            return f"joint {a.joint_names[i]!r} has another parent"
    return "the hierarchies differ"


# --- labels -----------------------------------------------------------------------------

BANDAI_PATTERN = r"dataset-\d+_(?P<action>.+?)_(?P<style>[^_]+)_\d+\.bvh"
_DATASET_PREFIX = re.compile(r"^dataset-\d+_")

Labeler = Callable[[Path], "str | None"]


def label_from_filename(path: str | os.PathLike, pattern: str = BANDAI_PATTERN) -> str | None:
    """The ``action`` group of ``pattern`` matched against the whole file name, or ``None``."""
    compiled = re.compile(pattern)
    if "action" not in compiled.groupindex:
        raise ValueError(f"label pattern {pattern!r} has no named group 'action'")
    m = compiled.fullmatch(Path(path).name)
    return m.group("action") if m else None


def _vocabulary(json_path: Path, key: str) -> list[str] | None:
    """``<key>_label.txt`` beside the JSON or in ``../cfg/`` (Bandai), one name a line."""
    for candidate in (
        json_path.parent / f"{key}_label.txt",
        json_path.parent.parent / "cfg" / f"{key}_label.txt",
    ):
        if candidate.is_file():
            lines = candidate.read_text(encoding="utf-8").splitlines()
            return [_DATASET_PREFIX.sub("", s.strip()) for s in lines if s.strip()]
    return None


def label_from_sidecar(path: str | os.PathLike, key: str = "content") -> str | None:
    """The label in the JSON file beside ``path`` (same stem), or ``None`` without one.

    The value under ``key`` is either the label itself or (Bandai-Namco) an index into
    ``<key>_label.txt`` found beside the JSON or in ``../cfg/``; the ``dataset-N_`` prefix of
    those names is removed, so labels agree with `label_from_filename`.
    """
    json_path = Path(path).with_suffix(".json")
    if not json_path.is_file():
        return None
    try:
        data = json.loads(json_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{json_path}: not a readable JSON label file ({exc})") from None
    if not isinstance(data, dict) or key not in data:
        raise ValueError(f"{json_path}: expected a JSON object with the key {key!r}")
    value = data[key]
    if isinstance(value, str):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        vocab = _vocabulary(json_path, key)
        if vocab is None:
            raise ValueError(
                f"{json_path}: {key!r} is an index ({value}) but no {key}_label.txt was found "
                "beside it or in ../cfg/"
            )
        if not 0 <= value < len(vocab):
            raise ValueError(f"{json_path}: {key!r} index {value} is outside 0..{len(vocab) - 1}")
        return vocab[value]
    raise ValueError(f"{json_path}: expected a name or an index under {key!r}, found {value!r}")


_ROLE_SUFFIX = re.compile(r"\s*\(\d+ subjects? - subject [A-Z]\)\s*$", re.IGNORECASE)


def labels_from_csv(
    csv_path: str | os.PathLike,
    key_column: str = "trial_id",
    label_column: str = "description",
    strip_role: bool = True,
) -> dict[str, str]:
    """``{key: label}`` from a CSV index (CMU: ``cmu_trials.csv``, keys ``"18_01"``).

    With ``strip_role`` a trailing ``"(2 subjects - subject A)"`` is removed, so both
    performers of a pair get the same label.
    """
    csv_path = Path(csv_path)
    try:
        with open(csv_path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            columns = reader.fieldnames or []
            for col in (key_column, label_column):
                if col not in columns:
                    raise ValueError(
                        f"{csv_path}: expected a column {col!r}; columns are {', '.join(columns)}"
                    )
            table = {}
            for row in reader:
                label = (row[label_column] or "").strip()
                if strip_role:
                    label = _ROLE_SUFFIX.sub("", label)
                table[(row[key_column] or "").strip()] = label
    except FileNotFoundError:
        raise ValueError(f"{csv_path}: CSV label index not found") from None
    return table


class CSVLabels:
    """A labeler that looks a file's stem up in a CSV index (see `labels_from_csv`)."""

    def __init__(self, csv_path: str | os.PathLike, **kwargs):
        self.table = labels_from_csv(csv_path, **kwargs)

    def __call__(self, path: Path) -> str | None:
        return self.table.get(Path(path).stem) or None


CMU_INDEX_NAME = "cmu_trials.csv"


def _labeler(labels) -> Labeler | None:
    if labels is None or labels == "none":
        return None
    if callable(labels):
        return labels
    if isinstance(labels, os.PathLike) or (isinstance(labels, str) and labels.endswith(".csv")):
        return CSVLabels(labels)
    if labels == "filename":
        return label_from_filename
    if labels == "sidecar":
        return label_from_sidecar
    if isinstance(labels, str) and "(?P<action>" in labels:
        return lambda p: label_from_filename(p, labels)
    raise ValueError(
        f"labels must be 'filename', 'sidecar', 'none', a regex with a group (?P<action>...), "
        f"a .csv index or a callable, got {labels!r}"
    )


def load_bvh_folder(
    folder: str | os.PathLike,
    labels="filename",
    *,
    fps: float | None = None,
    unit_scale: float | None = None,
    recursive: bool = False,
    **load_kwargs,
) -> tuple[list[Motion], list[int], tuple[str, ...], list[tuple[Path, str]]]:
    """Import every ``*.bvh`` in a folder (sorted by name), one person per file.

    Args:
        labels: ``"filename"`` (Bandai pattern), ``"sidecar"`` (JSON beside each file), a
            regex with a named group ``action`` matched against file names, a path to a
            ``.csv`` index (CMU), a callable ``path -> label or None``, or ``"none"``.
        fps, unit_scale, load_kwargs: passed to `load_bvh`.
    Returns:
        ``(motions, labels, class_names, skipped)``: labels index the sorted
        ``class_names`` (``-1`` everywhere with ``labels="none"``); ``skipped`` lists
        ``(path, reason)`` for files that failed to load or have no label.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: folder not found")
    labeler = _labeler(labels)
    files = sorted(folder.rglob("*.bvh") if recursive else folder.glob("*.bvh"))
    loaded: list[tuple[Motion, str | None]] = []
    skipped: list[tuple[Path, str]] = []
    for path in files:
        try:
            label = labeler(path) if labeler is not None else None
        except (ValueError, OSError) as exc:
            skipped.append((path, f"label: {exc}"))
            continue
        if labeler is not None and not label:
            skipped.append((path, "no label found for this file"))
            continue
        try:
            motion = load_bvh(path, fps=fps, unit_scale=unit_scale, action=label, **load_kwargs)
        except (ValueError, OSError) as exc:
            skipped.append((path, str(exc)))
            continue
        loaded.append((motion, label))
    class_names = tuple(sorted({label for _, label in loaded if label}))
    index = {name: i for i, name in enumerate(class_names)}
    motions = [m for m, _ in loaded]
    label_ids = [index[label] if label else -1 for _, label in loaded]
    return motions, label_ids, class_names, skipped
