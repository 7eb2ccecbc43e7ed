"""``main.py convert``: NTU ``.skeleton`` input, and the ``--rig`` choice of a BVH output."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from cli.commands import run_subcommand
from cli.convert import add_convert_subcommand
from core.data.bvh import load_bvh, load_bvh_take
from core.data.ntu import action_class_name, read_skeleton, sequence_to_motion
from core.data.synthetic import synthesize
from core.motion import Motion
from core.skeleton import NTU25


def convert(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="main.py")
    add_convert_subcommand(parser.add_subparsers(dest="command"))
    return run_subcommand(parser.parse_args(["convert", *argv]))


def write_skeleton(path: Path, bodies: int, frames: int = 8) -> Path:
    """An NTU ``.skeleton`` file: ``bodies`` NTU-25 bodies a metre apart, moving along x."""
    rest = synthesize("walk", 1, np.random.default_rng(0)).joints[0, 0].astype(np.float64)
    lines = [str(frames)]
    for f in range(frames):
        lines.append(str(bodies))
        for b in range(bodies):
            lines += [f"7205759403793{b} 0 1 2 1 2 0 0.01 -0.02 2", "25"]
            lines += [f"{x + b + 0.01 * f:.5f} {y:.5f} {z + 3:.5f} 250 200 960 540 1 0 0 0 2"
                      for x, y, z in rest]  # fmt: skip
    path.write_text("\n".join(lines) + "\n")
    return path


def test_an_ntu_skeleton_file_converts_as_prepare_reads_it(tmp_path, capsys):
    pair = write_skeleton(tmp_path / "S001C001P001R001A050.skeleton", bodies=2)  # two-person class
    assert convert([str(pair), "--out", str(tmp_path / "pair.npz")]) == 0
    motion = Motion.load_npz(tmp_path / "pair.npz")
    expected = sequence_to_motion(read_skeleton(pair), 2, smooth_sigma=3.0)
    assert motion.skeleton is NTU25 and motion.num_persons == 2 and motion.fps == 30.0
    assert motion.action == action_class_name(50)
    np.testing.assert_array_equal(motion.joints, expected.joints)
    assert "2 person(s), 8 frames at 30 fps, 25 joints" in capsys.readouterr().out

    one = write_skeleton(tmp_path / "S001C001P001R001A001.skeleton", bodies=2)  # one-person class
    out = tmp_path / "one.npz"
    assert convert([str(one), "--out", str(out), "--smooth-sigma", "0"]) == 0
    motion = Motion.load_npz(out)
    raw = sequence_to_motion(read_skeleton(one), 1, smooth_sigma=None)
    assert motion.num_persons == 1 and motion.action == action_class_name(1)
    np.testing.assert_array_equal(motion.joints, raw.joints)
    assert convert([str(one), "--out", str(out), "--persons", "2", "--fps", "15"]) == 0
    assert Motion.load_npz(out).num_persons == 2 and Motion.load_npz(out).fps == 15.0

    plain = write_skeleton(tmp_path / "capture.skeleton", bodies=1)  # not an NTU sample name
    assert convert([str(plain), "--out", str(tmp_path / "capture.bvh")]) == 0
    back = load_bvh(tmp_path / "capture.bvh")
    assert back.skeleton is NTU25 and back.action is None
    expected = sequence_to_motion(read_skeleton(plain), 1).joints
    np.testing.assert_allclose(back.joints, expected, atol=1e-3)


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (
            ["S001C001P001R001A001.skeleton", "--persons", "3"],
            "expected at least 3 detected bodies",
        ),
        (["S001C001P001R001A001.skeleton", "--unit-scale", "0.01"], "--unit-scale applies to .bvh"),
        (["S001C001P001R001A001.skeleton", "--persons", "0"], "--persons must be 1 or more"),
        (["S001C001P001R001A001.skeleton", "--smooth-sigma", "-1"], "--smooth-sigma must be 0 or"),
        (["S001C001P001R001A001.skeleton"] * 2, "a single .skeleton or .npz file"),
        (["clip.npz", "--persons", "2"], "--persons applies to NTU .skeleton input only"),
    ],
)
def test_bad_skeleton_conversions_are_one_line(tmp_path, capsys, monkeypatch, argv, phrase):
    monkeypatch.chdir(tmp_path)
    write_skeleton(tmp_path / "S001C001P001R001A001.skeleton", bodies=2)
    synthesize("walk", 1, np.random.default_rng(0)).save_npz(tmp_path / "clip.npz")
    assert convert([*argv, "--out", "out.npz"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and phrase in err, err
    assert not (tmp_path / "out.npz").exists()


def test_bvh_output_rig_choice_and_its_reported_error(tmp_path, capsys):
    m = synthesize("handshake", 2, np.random.default_rng(0))
    m.save_npz(tmp_path / "pair.npz")
    assert convert([str(tmp_path / "pair.npz"), "--out", str(tmp_path / "exact.bvh")]) == 0
    said = capsys.readouterr().out
    assert (
        "exact rig, 10 helper joints <Parent>_to_<Child>: joint positions read back from the "
        "BVH are off by max 0.0" in said
    )
    assert "SpineShoulder_to_Neck" in (tmp_path / "exact_p0.bvh").read_text()
    argv = [str(tmp_path / "pair.npz"), "--out", str(tmp_path / "plain.bvh"), "--rig", "plain"]
    assert convert(argv) == 0
    said = capsys.readouterr().out
    assert "plain rig: joint positions read back from the BVH are off by max " in said
    assert "_to_" not in (tmp_path / "plain_p0.bvh").read_text()
    for name in ("exact", "plain"):
        back = load_bvh_take([tmp_path / f"{name}_p0.bvh", tmp_path / f"{name}_p1.bvh"])
        assert back.skeleton is NTU25
        assert np.abs(back.joints - m.joints).max() <= 1e-3
    with pytest.raises(SystemExit):  # argparse refuses another rig, naming the choices
        convert([str(tmp_path / "pair.npz"), "--out", str(tmp_path / "x.bvh"), "--rig", "x"])
    assert "--rig: invalid choice: 'x'" in capsys.readouterr().err
