"""Fuzzing the BVH parser: any text, truncated or mangled files → a result or `BVHError`.

Every example has a deadline, so a parser that hangs (or goes quadratic) fails the test.
"""

from __future__ import annotations

import tempfile
from datetime import timedelta
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.data.bvh import BVHError, bvh_positions, load_bvh, parse_bvh_text

FUZZ = settings(
    max_examples=150,
    deadline=timedelta(seconds=2),
    suppress_health_check=[HealthCheck.too_slow],
)

VALID = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 0.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0.0 10.0 0.0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0.0 10.0 1.0
\t\t\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0.0 5.0 0.0
\t\t\t}
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 3.0 -40.0 0.0
\t\tCHANNELS 2 Xrotation Yposition
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 -40.0 0.0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 0 0 0 10 20 30 0 10 1 0 0 0 5 -40
1 91 0 5 0 0 10 20 30 0 10 1 0 0 0 10 -41
2 92 0 10 0 0 10 20 30 0 10 1 0 0 0 15 -42
"""

WORDS = [
    "HIERARCHY", "ROOT", "JOINT", "End", "Site", "{", "}", "OFFSET", "CHANNELS", "MOTION",
    "Frames:", "Frame", "Time:", "Xposition", "Yposition", "Zposition", "Xrotation",
    "Yrotation", "Zrotation", "0", "1", "3", "6", "-2.5", "0.01", "1e308", "nan", "inf", "x",
    "\n", "\r\n", "\r", "\t", "", "{}", "Frames:0", "1e999", "-0", "7",
]  # fmt: skip


def check(text: str) -> None:
    """Parsing either succeeds (and forward kinematics then works) or raises BVHError."""
    try:
        bvh = parse_bvh_text(text, source="fuzz.bvh")
    except BVHError as exc:
        assert str(exc).startswith("fuzz.bvh: ")
        return
    positions = bvh_positions(bvh)
    assert positions.shape == (bvh.num_frames, len(bvh.names), 3)


def test_the_seed_file_is_valid():
    bvh = parse_bvh_text(VALID)
    assert bvh.names == ["Hips", "Spine", "Head", "Head_End", "Leg", "Leg_End"]
    assert np.isfinite(bvh_positions(bvh)).all()


@FUZZ
@given(st.text(max_size=400))
def test_random_text(text):
    check(text)


@FUZZ
@given(st.lists(st.sampled_from(WORDS), max_size=120), st.sampled_from([" ", "\n", "\t"]))
def test_random_keyword_soup(words, sep):
    check("HIERARCHY\n" + sep.join(words))


@FUZZ
@given(st.integers(min_value=0, max_value=len(VALID)))
def test_truncated_files(cut):
    check(VALID[:cut])


@FUZZ
@given(
    st.lists(
        st.tuples(
            st.integers(min_value=0, max_value=len(VALID) - 1),
            st.integers(min_value=0, max_value=8),
            st.sampled_from(WORDS + [" ", "9", "-", "."]),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_mangled_files(edits):
    text = VALID
    for pos, width, word in edits:
        pos = min(pos, len(text))
        text = text[:pos] + word + text[pos + width :]
    check(text)


@settings(max_examples=60, deadline=timedelta(seconds=2),
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(st.binary(max_size=200) | st.sampled_from([VALID.encode(), VALID.encode("utf-16")]),
       st.sampled_from([None, 0.01, 1e300]))  # fmt: skip
def test_loading_files_raises_only_bvh_errors(data, scale):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.bvh"
        path.write_bytes(data)
        try:
            motion = load_bvh(path, unit_scale=scale)
        except BVHError:
            return
        assert np.isfinite(motion.joints).all()
