"""BVH text → `BVHData`: hierarchy, channels, frame time and the raw ``(frames, channels)``
motion array (the layout rules are in `core.data.bvh`). Any error raises `BVHError`, whose
message names the file, the line and what was expected there."""

from __future__ import annotations

import io
import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class BVHError(ValueError):
    """A BVH file is unreadable or does not follow the BVH layout."""


# Bounds checked before anything is allocated: the frame time (1e-4 s: 10,000 fps; an hour),
# and frames × nodes, which sizes the forward kinematics (about 200 bytes per node and frame
# at the peak: 2^22 is under 1 GiB; a longer take must be split).
MIN_FRAME_TIME = 1e-4
MAX_FRAME_TIME = 3600.0
MAX_NODE_FRAMES = 1 << 22

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}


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
    frames, frame_time, data = _parse_motion(
        source, text, match.end(), motion_line, total, len(names)
    )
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


def _parse_motion(source: str, text: str, pos: int, line: int, channels: int, nodes: int):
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
    frames_line = n
    frame_time, n, p = header_value(p, n + 1, _FRAME_TIME_RE, "Frame Time:", "seconds", float,
                                    lambda v: math.isfinite(v) and
                                    MIN_FRAME_TIME <= v <= MAX_FRAME_TIME,
                                    f"a positive frame time in seconds ({MIN_FRAME_TIME:g} "
                                    f"to {MAX_FRAME_TIME:g})")  # fmt: skip
    data_line = n + 1
    data = text[p:] if p <= len(text) else ""
    if frames * max(nodes, 1) > MAX_NODE_FRAMES:
        raise BVHError(f"{source}: line {frames_line}: expected at most {MAX_NODE_FRAMES} frames × "
                       f"nodes, found {frames} frames of {nodes} nodes (split the take)")  # fmt: skip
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
