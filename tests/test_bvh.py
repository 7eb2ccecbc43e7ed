"""BVH reader, labels, folder import, writer round trip and the ``convert`` command."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cli.convert import add_convert_subcommand
from core.data.bvh import (
    BANDAI_PATTERN,
    BVHError,
    CSVLabels,
    bvh_positions,
    infer_unit_scale,
    label_from_filename,
    label_from_sidecar,
    labels_from_csv,
    load_bvh,
    load_bvh_folder,
    load_bvh_take,
    parse_bvh_text,
    read_bvh,
)
from core.data.synthetic import synthesize
from core.export.bvh import bvh_paths, bvh_text, save_bvh
from core.geometry import euler_to_matrix, matrix_to_euler
from core.motion import Motion
from core.skeleton import NTU25, Skeleton

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BANDAI = DATA / "mocap" / "bandai_namco"
CMU = DATA / "mocap" / "cmu_two_person"
CMU_INDEX = DATA / "mocap" / "cmu_index" / "cmu_trials.csv"
ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def require(path: Path) -> Path:
    """Skip without the shared real data (a user's machine); fail under CI."""
    if not path.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"real data missing under CI: {path} (expected ../shared/data)")
        pytest.skip(f"real data not available: {path} is absent (../shared/data)")
    return path


def chain_bvh(root_channels: str, child_channels: str, rows, frame_time="0.0333333") -> str:
    """ROOT r → JOINT c → End Site, with the given CHANNELS lines and motion rows."""
    lines = [
        "HIERARCHY",
        "ROOT r",
        "{",
        "  OFFSET 1 2 3",
        f"  CHANNELS {root_channels}",
        "  JOINT c",
        "  {",
        "    OFFSET 0 10 0",
        f"    CHANNELS {child_channels}",
        "    End Site",
        "    {",
        "      OFFSET 0 0 5",
        "    }",
        "  }",
        "}",
        "MOTION",
        f"Frames: {len(rows)}",
        f"Frame Time: {frame_time}",
    ]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in rows]
    return "\n".join(lines) + "\n"


# --- parsing and forward kinematics -------------------------------------------------------


@pytest.mark.parametrize("root_order", ORDERS)
def test_rotation_orders_match_scipy(root_order):
    child_order = root_order[::-1]
    rng = np.random.default_rng(len(root_order) + ORDERS.index(root_order))
    rows = np.concatenate(
        [
            rng.uniform(-5, 5, (4, 3)),
            rng.uniform(-170, 170, (4, 3)),
            rng.uniform(-170, 170, (4, 3)),
        ],
        axis=1,
    ).round(6)  # as written to the text
    rc = " ".join(f"{a}rotation" for a in root_order)
    cc = " ".join(f"{a}rotation" for a in child_order)
    text = chain_bvh(f"6 Xposition Yposition Zposition {rc}", f"3 {cc}", rows)
    got = bvh_positions(parse_bvh_text(text))
    for f, row in enumerate(rows):
        r_root = Rotation.from_euler(root_order, row[3:6], degrees=True)  # intrinsic
        r_child = r_root * Rotation.from_euler(child_order, row[6:9], degrees=True)
        child = row[:3] + r_root.apply([0, 10, 0])
        end = child + r_child.apply([0, 0, 5])
        np.testing.assert_allclose(got[f], [row[:3], child, end], atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_decomposition_inverts_composition(order):
    rng = np.random.default_rng(1)
    mats = Rotation.random(50, random_state=rng).as_matrix()
    mats = np.concatenate([mats, euler_to_matrix(np.array([[30.0, 90.0, 0.0]]), order)])
    angles = matrix_to_euler(mats, order)
    np.testing.assert_allclose(euler_to_matrix(angles, order), mats, atol=1e-9)
    ref = Rotation.from_euler(order, angles[:-1], degrees=True).as_matrix()
    np.testing.assert_allclose(ref, mats[:-1], atol=1e-9)


def test_line_endings_and_whitespace_do_not_matter():
    rows = [[0, 0, 0, 10, 20, 30, 5, 6, 7], [1, 2, 3, -10, 0, 45, 0, 0, 90]]
    text = chain_bvh(
        "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "3 Zrotation Xrotation Yrotation",
        rows,
    )
    ref = bvh_positions(parse_bvh_text(text))
    variants = [
        text.replace("\n", "\r\n"),
        text.replace("\n", "\r"),
        "\ufeff" + text.replace("  ", "\t").replace(" ", " \t "),
        text.replace("\n", "  \n"),
    ]
    for v in variants:
        np.testing.assert_allclose(bvh_positions(parse_bvh_text(v)), ref, atol=1e-12)


def test_structure_fields():
    text = chain_bvh("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                     "3 zrotation XROTATION Yrotation", [[0] * 9] * 3, frame_time=".0083333")  # fmt: skip
    b = parse_bvh_text(text, source="x.bvh")
    assert b.names == ["r", "c", "c_End"]
    assert b.parents == [-1, 0, 1]
    assert b.is_end_site == [False, False, True]
    assert b.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    assert b.channel_start == [0, 6, 9]
    assert b.motion.shape == (3, 9)
    assert b.fps == 120.0
    np.testing.assert_array_equal(b.offsets, [[1, 2, 3], [0, 10, 0], [0, 0, 5]])


def test_root_without_position_channels_stays_at_its_offset():
    text = chain_bvh("3 Zrotation Xrotation Yrotation", "3 Zrotation Xrotation Yrotation",
                     [[0, 0, 90, 0, 0, 0], [0, 0, 0, 0, 0, 0]])  # fmt: skip
    p = bvh_positions(parse_bvh_text(text))
    np.testing.assert_allclose(p[:, 0], [[1, 2, 3], [1, 2, 3]])
    np.testing.assert_allclose(p[0, 1], [1, 12, 3], atol=1e-9)  # 90° about Y keeps +Y
    np.testing.assert_allclose(p[0, 2], [1 + 5, 12, 3], atol=1e-9)  # and turns +Z into +X


def test_position_channels_on_a_child_replace_its_offset():
    text = chain_bvh("3 Xposition Yposition Zposition",
                     "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                     [[0, 0, 0, 4, 5, 6, 0, 0, 0]])  # fmt: skip
    p = bvh_positions(parse_bvh_text(text))
    np.testing.assert_allclose(p[0, 1], [4, 5, 6])
    # Only some position channels: the others keep the OFFSET component.
    text = chain_bvh("3 Xposition Yposition Zposition", "2 Yposition Xrotation", [[0, 0, 0, 7, 0]])
    p = bvh_positions(parse_bvh_text(text))
    np.testing.assert_allclose(p[0, 1], [0, 7, 0])


def test_end_sites_dropped_by_default_and_kept_on_request(tmp_path):
    rows = [[0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 10, 0, 0, 0, 0, 0]]
    path = tmp_path / "arm.bvh"
    path.write_text(chain_bvh("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                              "3 Zrotation Xrotation Yrotation", rows))  # fmt: skip
    m = load_bvh(path, unit_scale=0.01)
    assert m.skeleton.joint_names == ("r", "c")
    m = load_bvh(path, unit_scale=0.01, keep_end_sites=True)
    assert m.skeleton.joint_names == ("r", "c", "c_End")
    assert m.skeleton.parents == (-1, 0, 1)
    np.testing.assert_allclose(m.joints[0, 0, 2], [0.0, 0.1, 0.05], atol=1e-7)


def _trajectory_rig(rows) -> str:
    """ref (trajectory node) → hips → two legs (End Sites)."""
    legs = "".join(
        f"    JOINT {side}\n    {{\n      OFFSET {x} -9 0\n      CHANNELS 1 Xrotation\n"
        "      End Site\n      {\n        OFFSET 0 -9 0\n      }\n    }\n"
        for side, x in (("leg_l", 2), ("leg_r", -2))
    )
    head = (
        "HIERARCHY\nROOT ref\n{\n  OFFSET 0 0 0\n"
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "  JOINT hips\n  {\n    OFFSET 0 18 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
        f"{legs}  }}\n}}\nMOTION\nFrames: {len(rows)}\nFrame Time: 0.04\n"
    )
    return head + "".join(" ".join(str(v) for v in row) + "\n" for row in rows)


def test_non_rotating_trajectory_root_is_dropped(tmp_path):
    rows = [[0] * 11, [0, 0, 5, 0, 0, 0, 10, 0, 0, 0, 0]]  # ref moves along Z, never rotates
    path = tmp_path / "r.bvh"
    path.write_text(_trajectory_rig(rows))
    m = load_bvh(path, unit_scale=0.1)
    assert m.skeleton.joint_names == ("hips", "leg_l", "leg_r")
    assert m.metadata["dropped_static_joints"] == ["ref"]
    np.testing.assert_allclose(m.joints[0, 1, 0], [0, 1.8, 0.5], atol=1e-7)  # ref's motion kept
    assert load_bvh(path, drop_static_root=False).skeleton.joint_names[0] == "ref"
    rows[1][3] = 1.0  # a root that rotates stays
    path.write_text(_trajectory_rig(rows))
    assert load_bvh(path, unit_scale=0.1).skeleton.joint_names[0] == "ref"
    # A plain chain (no joint with several children) is never cut, moving or not.
    path.write_text(chain_bvh("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                              "3 Zrotation Xrotation Yrotation", [[0] * 9] * 3))  # fmt: skip
    assert load_bvh(path, unit_scale=0.1).skeleton.joint_names == ("r", "c")


MALFORMED = [
    ("HIERARCHY\nROOT a\n{\n  OFFSET 0 0 x\n}\n", 4, "OFFSET z"),
    ("HIERARCHY\nROOT a\n  OFFSET 0 0 0\n", 3, "expected {"),
    ("HIERARCHY\nROOT a\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xrotation Wrotation Zrotation\n}\n", 5,
     "channel name"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation\nJOINT b\n{\n", 6,
     "channel name"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 9 Xrotation\n}\n", 5, "channel count"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 2 Xrotation Xrotation\n}\n", 5, "each channel"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nJOINT a\n{\nOFFSET 0 0 0\n}\n}\n", 5, "unique"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nFOO\n}\n", 5, "OFFSET, CHANNELS, JOINT"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nROOT b\n{\nOFFSET 0 0 0\n}\nMOTION\n", 6,
     "several ROOT"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n", 4, "found end of file"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\n", 5, "MOTION"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nMOTION\nFrames: 1\n", 5, "found MOTION"),
    ("ROOT a\n", 1, "HIERARCHY"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrame Time: 0.1\n", 7, "Frames:"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: two\n", 7, "frame count"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 0\n", 8,
     "positive frame time"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: 2\n"
     "Frame Time: 0.1\n1\nabc\n", 11, "expected a number"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: 2\n"
     "Frame Time: 0.1\n1\nnan\n", 11, "finite"),
    ("HIERARCHY\r\nROOT a\r\n{\r\n\tOFFSET 0 0 0\r\n\tEnd Site\r\n\t{\r\n\tCHANNELS 0\r\n", 7,
     "expected OFFSET"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nEnd Site\n{\nOFFSET 0 0 1\nCHANNELS 0\n", 8,
     "} (an End Site"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "line", "phrase"), MALFORMED)
def test_malformed_files_name_the_line(text, line, phrase):
    with pytest.raises(BVHError) as info:
        parse_bvh_text(text, source="bad.bvh")
    message = str(info.value)
    assert message.startswith(f"bad.bvh: line {line}: expected"), message
    assert phrase in message


def _three_frames() -> str:
    return chain_bvh("3 Xposition Yposition Zposition", "3 Zrotation Xrotation Yrotation",
                     [[1, 2, 3, 4, 5, 6]] * 3)  # fmt: skip


def test_truncated_motion_data():
    text = _three_frames()  # frames on lines 19-21
    lines = text.splitlines()
    with pytest.raises(BVHError, match=r"line 21: expected 6 channel values for frame 3, found 2 "
                                       r"\(truncated"):  # fmt: skip
        parse_bvh_text("\n".join(lines[:-1] + ["1 2"]))
    with pytest.raises(BVHError, match=r"line 21: expected 3 frames .*found only 2 \(truncated"):
        parse_bvh_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(BVHError, match=r"line 19: expected 3 frames.*no motion data"):
        parse_bvh_text("\n".join(lines[:18]))
    with pytest.raises(BVHError, match=r"line 22: expected end of file after 3 frames"):
        parse_bvh_text(text + "1 2 3 4 5 6\n")
    # Frames wrapped over several lines are fine when the count is right.
    wrapped = "\n".join(lines[:18] + ["1 2 3", "4 5 6 1 2 3 4", "5 6", "1 2 3 4 5 6"])
    assert parse_bvh_text(wrapped).motion.shape == (3, 6)


def test_error_names_the_file(tmp_path):
    path = tmp_path / "broken.bvh"
    path.write_text("HIERARCHY\nROOT a\n{\n")
    with pytest.raises(BVHError, match=r"broken\.bvh: line 3: expected OFFSET"):
        read_bvh(path)
    with pytest.raises(BVHError, match="file not found"):
        read_bvh(tmp_path / "missing.bvh")


# --- units, axes, resampling ---------------------------------------------------------------


def _standing_bvh(height_units: float, frames: int = 2, frame_time: float = 1 / 30) -> str:
    h = height_units
    rows = "\n".join(
        f"{i * 0.01 * h:.6f} {0.55 * h:.6f} 0 0 0 0 0 0 0 0 0 0" for i in range(frames)
    )
    return (
        "HIERARCHY\nROOT hips\n{\n OFFSET 0 0 0\n"
        " CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        f" JOINT head\n {{\n  OFFSET 0 {0.4 * h:.6f} 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
        f"  End Site\n  {{\n   OFFSET 0 {0.05 * h:.6f} 0\n  }}\n }}\n"
        f" JOINT foot\n {{\n  OFFSET 0 {-0.55 * h:.6f} 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
        f"  End Site\n  {{\n   OFFSET 0 0 1\n  }}\n }}\n}}\n"
        f"MOTION\nFrames: {frames}\nFrame Time: {frame_time:.7f}\n{rows}\n"
    )


@pytest.mark.parametrize(("scale", "height_m"), [(1.0, 1.75), (0.01, 1.6), (0.001, 1.8),
                                                 (0.0254, 1.7), (0.056444, 1.7), (0.01, 1.1)])  # fmt: skip
def test_unit_inference(tmp_path, scale, height_m):
    path = tmp_path / "fig.bvh"
    path.write_text(_standing_bvh(height_m / scale))
    m = load_bvh(path)
    assert m.metadata["unit_scale"] == scale and m.metadata["unit_inferred"]
    extent = m.joints[0, 0, :, 1].max() - m.joints[0, 0, :, 1].min()
    assert abs(extent - 0.95 * height_m) < 1e-4
    m = load_bvh(path, unit_scale=0.5)
    assert m.metadata["unit_scale"] == 0.5 and not m.metadata["unit_inferred"]


def test_unit_inference_needs_a_height():
    with pytest.raises(BVHError, match="unit_scale"):
        infer_unit_scale(0.0, "flat.bvh")


def test_z_up_files_are_turned_y_up(tmp_path):
    text = _standing_bvh(170.0).replace("OFFSET 0 68.000000 0", "OFFSET 0 0 68.000000")
    text = text.replace("OFFSET 0 -93.500000 0", "OFFSET 0 0 -93.500000")
    text = text.replace("0 93.500000 0 0 0 0", "0 0 93.500000 0 0 0")
    path = tmp_path / "zup.bvh"
    path.write_text(text)
    m = load_bvh(path, up_axis="z")
    assert m.metadata["unit_scale"] == 0.01
    head = m.skeleton.index("head")
    np.testing.assert_allclose(m.joints[0, 0, head], [0.0, 1.615, 0.0], atol=1e-6)


def test_resampling_is_linear(tmp_path):
    path = tmp_path / "walk.bvh"
    path.write_text(_standing_bvh(170.0, frames=121, frame_time=1 / 120))
    m = load_bvh(path, fps=30)
    assert m.fps == 30.0 and m.num_frames == 31
    np.testing.assert_allclose(m.joints[0, :, 0, 0], np.arange(31) * 4 * 0.017, atol=1e-6)
    assert load_bvh(path).num_frames == 121


# --- takes, folders and labels ------------------------------------------------------------


def test_take_requires_one_skeleton_and_cuts_to_the_shortest(tmp_path):
    a, b, c = tmp_path / "a.bvh", tmp_path / "b.bvh", tmp_path / "c.bvh"
    a.write_text(_standing_bvh(170.0, frames=5))
    b.write_text(_standing_bvh(160.0, frames=3))
    c.write_text(_standing_bvh(170.0).replace("foot", "toe"))
    m = load_bvh_take([a, b])
    assert m.joints.shape == (2, 3, 3, 3)
    assert m.metadata["source_frames"] == [5, 3]
    with pytest.raises(BVHError, match=r"c\.bvh: expected the same skeleton as .*a\.bvh"):
        load_bvh_take([a, c])
    d = tmp_path / "d.bvh"
    d.write_text(_standing_bvh(170.0, frames=4, frame_time=1 / 60))
    with pytest.raises(BVHError, match="frame rate"):
        load_bvh_take([a, d])
    assert load_bvh_take([a, d], fps=30).num_frames == 2


def test_folder_import_skips_bad_files_with_reasons(tmp_path):
    good = tmp_path / "dataset-1_walk_happy_001.bvh"
    good.write_text(_standing_bvh(170.0))
    (tmp_path / "dataset-1_run_sad_002.bvh").write_text(_standing_bvh(170.0)[:-30])
    (tmp_path / "notes.bvh").write_text(_standing_bvh(170.0))
    (tmp_path / "dataset-1_bow_old_003.bvh").write_bytes(b"\x00\xff garbage")
    motions, labels, names, skipped = load_bvh_folder(tmp_path)
    assert [m.metadata["source"] for m in motions] == [str(good)]
    assert names == ("walk",) and labels == [0] and motions[0].action == "walk"
    reasons = {p.name: r for p, r in skipped}
    assert set(reasons) == {"dataset-1_run_sad_002.bvh", "notes.bvh", "dataset-1_bow_old_003.bvh"}
    assert "truncated" in reasons["dataset-1_run_sad_002.bvh"]
    assert "no label" in reasons["notes.bvh"]
    assert "line 1: expected HIERARCHY" in reasons["dataset-1_bow_old_003.bvh"]
    motions, labels, names, skipped = load_bvh_folder(tmp_path, labels="none")
    assert len(motions) == 2 and labels == [-1, -1] and names == ()


def test_label_sources(tmp_path):
    assert label_from_filename("x/dataset-2_walk-turn-left_masculine_003.bvh") == "walk-turn-left"
    assert label_from_filename("18_01.bvh") is None
    assert label_from_filename("jump-07.bvh", r"(?P<action>[a-z]+)-\d+\.bvh") == "jump"
    with pytest.raises(ValueError, match="action"):
        label_from_filename("a.bvh", r".*")
    clip = tmp_path / "data" / "clip.bvh"
    clip.parent.mkdir()
    assert label_from_sidecar(clip) is None
    clip.with_suffix(".json").write_text(json.dumps({"content": "wave", "style": "sad"}))
    assert label_from_sidecar(clip) == "wave" and label_from_sidecar(clip, "style") == "sad"
    clip.with_suffix(".json").write_text(json.dumps({"content": 1, "style": 0}))
    with pytest.raises(ValueError, match="content_label.txt"):
        label_from_sidecar(clip)
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "content_label.txt").write_text("dataset-9_walk\ndataset-9_wave\n")
    assert label_from_sidecar(clip) == "wave"
    csv_path = tmp_path / "index.csv"
    csv_path.write_text('trial_id,description\n07_01,"walk (2 subjects - subject B)"\n')
    assert CSVLabels(csv_path)(Path("07_01.bvh")) == "walk"
    assert labels_from_csv(csv_path, strip_role=False)["07_01"] == "walk (2 subjects - subject B)"
    with pytest.raises(ValueError, match="column 'label'"):
        labels_from_csv(csv_path, label_column="label")


# --- real data ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bandai():
    root = require(BANDAI)
    start = time.perf_counter()
    sets = {name: load_bvh_folder(root / name / "data") for name in ("ds1", "ds2_subset")}
    return sets, time.perf_counter() - start


def test_all_bandai_clips_load(bandai):
    sets, seconds = bandai
    counts = {name: len(s[0]) for name, s in sets.items()}
    assert counts == {"ds1": 174, "ds2_subset": 210}
    assert all(not s[3] for s in sets.values()), [s[3] for s in sets.values()]
    assert seconds < 20.0, f"loading the 384 Bandai clips took {seconds:.1f} s"
    per_set = {name: set(s[2]) for name, s in sets.items()}
    assert len(per_set["ds1"]) == 16 and len(per_set["ds2_subset"]) == 10  # dance-long: no clip
    assert per_set["ds1"] & per_set["ds2_subset"] == {"walk", "run"}
    qualified = {f"{n}/{a}" for n, actions in per_set.items() for a in actions}
    assert len(qualified) == 26 and len(per_set["ds1"] | per_set["ds2_subset"]) == 24
    # The label vocabularies (cfg/content_label.txt) hold 17 + 10 = 27 actions.
    vocab = [(BANDAI / n / "cfg" / "content_label.txt").read_text().split() for n in per_set]
    assert sum(len(v) for v in vocab) == 27
    for motions, labels, names, _ in sets.values():
        for m, label in zip(motions, labels, strict=True):
            assert m.action == names[label]
            assert m.skeleton.num_joints == 21 and m.skeleton.joint_names[0] == "Hips"
            assert m.fps == 30.0 and m.metadata["unit_scale"] == 0.01
            assert m.metadata["dropped_static_joints"] == ["joint_Root"]
            extent = m.joints[0, :, :, 1].max(axis=1) - m.joints[0, :, :, 1].min(axis=1)
            assert 1.0 < extent.max() < 2.1
            assert m.joints[0, :, :, 1].min() > -0.1  # on or above the floor


def test_bandai_sidecar_labels_agree_with_file_names():
    root = require(BANDAI)
    files = sorted(root.glob("*/data/*.bvh"))
    assert len(files) == 384
    for f in files:
        assert label_from_sidecar(f) == label_from_filename(f), f
        assert label_from_sidecar(f, "style") == label_from_filename(
            f, BANDAI_PATTERN.replace("?P<action>", "?:").replace("?P<style>", "?P<action>")
        ), f


def test_cmu_pair_is_one_two_person_take():
    folder = require(CMU)
    m = load_bvh_take([folder / "18_01.bvh", folder / "19_01.bvh"])
    assert m.joints.shape == (2, 304, 31, 3)
    assert m.fps == 120.0
    assert m.metadata["unit_scale"] == 0.056444 and m.metadata["unit_inferred"]
    start = np.linalg.norm(m.joints[0, 0, 0] - m.joints[1, 0, 0])
    assert 1.8 < start < 2.2, start
    sk = m.skeleton
    for name, limit in (("RightHand", 0.4), ("RightHandIndex1", 0.3)):
        d = np.linalg.norm(m.joints[0, :, sk.index(name)] - m.joints[1, :, sk.index(name)], axis=-1)
        assert d.min() < limit, (name, d.min())
        assert abs(int(d.argmin()) - 123) <= 10, (name, int(d.argmin()))
    # Frame 0 is a T-pose: arms level with the shoulders, hands far apart.
    for p in range(2):
        j = m.joints[p, 0]
        for side in ("Left", "Right"):
            assert abs(j[sk.index(f"{side}Hand"), 1] - j[sk.index(f"{side}Arm"), 1]) < 0.1
        assert np.linalg.norm(j[sk.index("LeftHand")] - j[sk.index("RightHand")]) > 1.1
    labels = CSVLabels(require(CMU_INDEX))
    assert labels(folder / "18_01.bvh") == labels(folder / "19_01.bvh") == "walk, shake hands"


# --- writer ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("action", "persons", "order"),
                         [("walk", 1, "ZXY"), ("jump", 1, "XYZ"), ("handshake", 2, "ZXY")])  # fmt: skip
def test_writer_round_trip_synthetic(tmp_path, action, persons, order):
    m = synthesize(action, persons, np.random.default_rng(0))
    paths = save_bvh(m, tmp_path / "clip.bvh", rotation_order=order)
    assert paths == bvh_paths(tmp_path / "clip.bvh", persons)
    if persons > 1:
        assert [p.name for p in paths] == ["clip_p0.bvh", "clip_p1.bvh"]
    back = load_bvh_take(paths)
    assert back.skeleton is NTU25 and back.fps == m.fps
    assert back.metadata["unit_scale"] == 1.0
    err = np.linalg.norm(back.joints - m.joints, axis=-1).max()
    assert err <= 1e-3, f"round-trip error {err * 1000:.3f} mm"
    for p, path in enumerate(paths):  # each file alone is in the shared world frame
        alone = load_bvh(path, unit_scale=1.0)
        assert np.abs(alone.joints[0] - m.joints[p]).max() <= 1e-3
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(p.name for p in paths)


def test_writer_round_trip_bandai(tmp_path):
    clip = require(BANDAI) / "ds1" / "data" / "dataset-1_punch_normal_001.bvh"
    m = load_bvh(clip)
    for order, scale in (("ZXY", 0.01), ("XYZ", 1.0)):
        (path,) = save_bvh(m, tmp_path / "punch.bvh", rotation_order=order, unit_scale=scale)
        back = load_bvh(path)
        assert back.skeleton.joint_names == m.skeleton.joint_names
        assert back.metadata["unit_scale"] == scale
        assert np.linalg.norm(back.joints - m.joints, axis=-1).max() <= 1e-3


def test_writer_handles_zero_length_bones_and_custom_rigs(tmp_path):
    sk = Skeleton.from_hierarchy("rig", [("root", None), ("hip", "root"), ("knee", "hip"),
                                         ("spine", "root"), ("head", "spine")])  # fmt: skip
    t = np.linspace(0, 1, 20)
    j = np.zeros((1, 20, 5, 3))
    j[0, :, 0] = np.stack([t, np.full(20, 1.0), np.zeros(20)], 1)
    j[0, :, 1] = j[0, :, 0]  # zero-length bone
    j[0, :, 2] = j[0, :, 1] + np.stack([np.sin(t), -np.cos(t), np.zeros(20)], 1) * 0.9
    j[0, :, 3] = j[0, :, 0] + [0, 0.5, 0]
    j[0, :, 4] = j[0, :, 3] + np.stack([np.zeros(20), np.cos(t), np.sin(t)], 1) * 0.3
    m = Motion(j, sk, fps=25.0)
    (path,) = save_bvh(m, tmp_path / "rig.bvh")
    back = load_bvh(path, unit_scale=1.0)
    assert back.skeleton.joint_names == sk.joint_names and back.fps == 25.0
    assert np.abs(back.joints - m.joints).max() < 1e-4


@pytest.mark.parametrize(("rig", "written"), [("plain", 25), ("exact", 35)])
def test_written_header_has_the_layout_blender_expects(rig, written):
    m = synthesize("wave", 1, np.random.default_rng(0))
    text = bvh_text(m.joints[0], m.skeleton, m.fps, "ZXY", rig=rig)
    lines = [ln.strip() for ln in text.splitlines()]
    assert lines[0] == "HIERARCHY"
    assert lines[1] == "ROOT SpineBase" and lines[2] == "{"
    assert lines[3].split()[0] == "OFFSET" and len(lines[3].split()) == 4
    assert lines[4] == "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    motion_at = lines.index("MOTION")
    header = lines[:motion_at]
    assert header.count("{") == header.count("}") and header[-1] == "}"
    joints, end_sites, leaves_seen = 1, 0, []
    for k, ln in enumerate(header[5:], start=5):
        word = ln.split()[0] if ln else ""
        if word in ("{", "}"):
            continue
        elif word == "JOINT":
            joints += 1
            assert header[k + 1] == "{"
            assert header[k + 2].split()[0] == "OFFSET" and len(header[k + 2].split()) == 4
            assert header[k + 3] == "CHANNELS 3 Zrotation Xrotation Yrotation"
        elif ln == "End Site":
            end_sites += 1
            leaves_seen.append(header[k - 4].split()[1] if header[k - 4].startswith("JOINT")
                               else None)  # fmt: skip
            assert header[k + 1] == "{" and header[k + 2].split()[0] == "OFFSET"
            assert header[k + 3] == "}"
            assert np.linalg.norm([float(v) for v in header[k + 2].split()[1:]]) > 0
        else:
            assert word in ("OFFSET", "CHANNELS"), ln
    assert joints == written  # exact: + 10 helper joints (docs/export.md)
    leaves = {n for i, n in enumerate(NTU25.joint_names) if i not in NTU25.parents}
    assert end_sites == len(leaves) and set(leaves_seen) == leaves
    assert lines[motion_at + 1] == f"Frames: {m.num_frames}"
    assert lines[motion_at + 2].startswith("Frame Time: ")
    assert abs(float(lines[motion_at + 2].split()[2]) - 1 / 30) < 1e-7
    rows = lines[motion_at + 3 :]
    assert len(rows) == m.num_frames
    assert all(len(r.split()) == 6 + 3 * (written - 1) for r in rows)
    assert "\t" in text and "\r" not in text


def test_writer_rejects_bad_input(tmp_path):
    m = synthesize("walk", 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="rotation order"):
        save_bvh(m, tmp_path / "a.bvh", rotation_order="XXY")
    with pytest.raises(ValueError, match=r"\.bvh"):
        save_bvh(m, tmp_path / "a.txt")
    m.joints[0, 3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        save_bvh(m, tmp_path / "a.bvh")
    assert list(tmp_path.iterdir()) == []


# --- convert --------------------------------------------------------------------------------


def _convert(argv: list[str]) -> int:
    from cli.commands import run_subcommand

    parser = argparse.ArgumentParser(prog="main.py")
    add_convert_subcommand(parser.add_subparsers(dest="command"))
    return run_subcommand(parser.parse_args(["convert", *argv]))


def test_convert_between_bvh_and_npz(tmp_path, capsys):
    m = synthesize("handshake", 2, np.random.default_rng(0))
    npz = tmp_path / "pair.npz"
    m.save_npz(npz)
    assert _convert([str(npz), "--out", str(tmp_path / "pair.bvh")]) == 0
    assert (tmp_path / "pair_p0.bvh").exists() and (tmp_path / "pair_p1.bvh").exists()
    back = tmp_path / "back.npz"
    files = [str(tmp_path / "pair_p0.bvh"), str(tmp_path / "pair_p1.bvh")]
    assert _convert([*files, "--out", str(back), "--fps", "15", "--action", "handshake"]) == 0
    loaded = Motion.load_npz(back)
    assert loaded.num_persons == 2 and loaded.fps == 15.0 and loaded.action == "handshake"
    assert loaded.skeleton is NTU25
    np.testing.assert_allclose(loaded.joints[:, 1], m.joints[:, 2], atol=1e-3)
    assert "wrote" in capsys.readouterr().out


def test_convert_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "S001C001P001R001A001.skeleton").write_text("1\n")
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0\n}\n")
    out = tmp_path / "out.npz"
    cases = [
        ([str(tmp_path / "S001C001P001R001A001.skeleton")], "S001C001P001R001A001.skeleton: line 2"),
        ([str(tmp_path / "bad.bvh")], "bad.bvh: line 5: expected OFFSET z"),
        ([str(tmp_path / "missing.bvh")], "file not found"),
        ([str(tmp_path / "bad.bvh"), "--unit-scale", "-1"], "--unit-scale must be a positive"),
        ([str(tmp_path / "x.fbx")], "unsupported input format"),
    ]  # fmt: skip
    for argv, phrase in cases:
        assert _convert([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error: ") and phrase in err, err
    assert _convert([str(tmp_path / "bad.bvh"), "--out", str(tmp_path / "o.txt")]) == 2
    assert "must be a .npz or .bvh" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "S001C001P001R001A001.skeleton",
        "bad.bvh",
    ]
