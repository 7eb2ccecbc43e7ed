"""Fuzzing the NTU ``.skeleton`` parser: random, truncated and mangled text → a result or
`NTUError`, nothing else.

Every example has a deadline, so a parser that hangs (or goes quadratic) fails the test.
"""

from __future__ import annotations

import tempfile
from datetime import timedelta
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bench.fuzz import ntu_text
from core.data.ntu import NTUError, parse_skeleton_text, read_skeleton, sequence_to_motion

FUZZ = settings(
    max_examples=150,
    deadline=timedelta(seconds=2),
    suppress_health_check=[HealthCheck.too_slow],
)


def _valid_text(frames: int = 3, bodies: int = 2) -> str:
    return ntu_text(frames, bodies)


VALID = _valid_text()
VALID_TOKENS = VALID.split()
ODD_TOKENS = ["", "nan", "inf", "-inf", "1e999", "1e300", "-3e38", "9999.9", "-1", "0", "25", "26", "999999999999",
              "1" * 5000, "٣", "1_0", "0x10", "１", "abc", "1.5", "--", "\x00", "é"]  # fmt: skip


def _parse(text: str):
    """Parse, then build a motion from what parsed: only NTUError may escape."""
    try:
        seq = parse_skeleton_text(text, "fuzz.skeleton")
    except NTUError:
        return None
    for persons in (1, 2):
        try:
            motion = sequence_to_motion(seq, persons, smooth_sigma=3.0)
        except NTUError:
            continue
        assert motion.joints.shape[:2] == (persons, seq.num_frames)
        assert np.isfinite(motion.joints).all()
    return seq


@FUZZ
@given(st.text(max_size=400))
def test_random_text(text):
    _parse(text)


@FUZZ
@given(st.lists(st.sampled_from(VALID_TOKENS[:60] + ODD_TOKENS + ["\n", "\n", " "]), max_size=200))
def test_random_token_soup(tokens):
    _parse(" ".join(tokens))


@FUZZ
@given(st.integers(min_value=0, max_value=len(VALID)))
def test_truncated_valid_file(cut):
    seq = _parse(VALID[:cut])
    if cut == len(VALID):
        assert seq is not None and seq.num_frames == 3


@FUZZ
@given(
    st.lists(
        st.tuples(st.integers(0, len(VALID_TOKENS) - 1), st.sampled_from(ODD_TOKENS)),
        min_size=1,
        max_size=4,
    )
)
def test_mangled_tokens(edits):
    lines = [line.split() for line in VALID.split("\n")]
    positions = [(i, k) for i, line in enumerate(lines) for k in range(len(line))]
    for index, token in edits:
        i, k = positions[index]
        lines[i][k] = token
    _parse("\n".join(" ".join(line) for line in lines))


@FUZZ
@given(st.lists(st.integers(0, VALID.count("\n") - 1), min_size=1, max_size=5), st.booleans())
def test_dropped_or_repeated_lines(indices, repeat):
    lines = VALID.split("\n")
    for i in sorted(set(indices), reverse=True):
        if repeat:
            lines.insert(i, lines[i])
        else:
            del lines[i]
    _parse("\n".join(lines))


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes_from_a_file(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "S001C001P001R001A001.skeleton"
        path.write_bytes(data)
        try:
            read_skeleton(path)
        except NTUError:
            pass
