"""``prepare`` says why nothing was prepared: the person count that would work, or the
commonest reasons files were skipped."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from test_convert import write_skeleton

from cli.commands import run_subcommand
from cli.prepare import add_prepare_subcommand
from core.data.bvh import load_bvh
from core.data.prepare import PrepareError, prepare
from core.data.synthetic import synthesize
from core.export.bvh import save_bvh

TWO_PERSON = ("S001C001P001R001A050", "S001C001P002R001A051", "S002C001P001R001A106")


def test_a_folder_of_two_person_classes_asks_for_persons_2(tmp_path, capsys):
    source = tmp_path / "ntu"
    source.mkdir()
    for name in TWO_PERSON:
        write_skeleton(source / f"{name}.skeleton", bodies=2)
    with pytest.raises(PrepareError) as caught:
        prepare("ntu120", source, tmp_path / "cache", progress=False)
    assert str(caught.value) == (
        f"{source}: no clip could be prepared: 3 files found, all in 2-person classes "
        "(ntu120-2p; none in ntu120-1p): pass --persons 2"
    )
    assert not (tmp_path / "cache").exists()

    parser = argparse.ArgumentParser(prog="main.py")
    add_prepare_subcommand(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["prepare", "--dataset", "ntu120", "--source", str(source),
                              "--out", str(tmp_path / "cache"), "--no-progress"])  # fmt: skip
    assert run_subcommand(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.endswith("pass --persons 2\n")

    args.persons = 2
    assert run_subcommand(args) == 0  # and so it does
    assert "ntu120-2p" in capsys.readouterr().out


def test_files_that_are_all_skipped_are_summed_up_by_reason(tmp_path):
    source = tmp_path / "ntu"
    source.mkdir()
    for name in ("S001C001P001R001A001", "S001C001P002R001A002"):
        (source / f"{name}.skeleton").write_text("0\n")  # no frames
    write_skeleton(source / "S001C001P003R001A003.skeleton", bodies=1).write_text("1\n1\n")
    with pytest.raises(PrepareError) as caught:
        prepare("ntu120", source, tmp_path / "cache", persons=1, progress=False)
    message = str(caught.value)
    assert message.startswith(f"{source}: no clip could be prepared: all 3 files skipped: ")
    assert (
        "2 × expected at least one frame, found a frame count of 0 (e.g. S001C001P001R001A001"
        in message
    )
    assert "1 × line 3: " in message and str(source / "S001") not in message  # names, not paths


def test_a_bvh_folder_with_no_usable_clip_says_why(tmp_path):
    source = tmp_path / "bvh"
    source.mkdir()
    m = synthesize("walk", 1, np.random.default_rng(0))
    save_bvh(m, source / "unlabelled.bvh")
    assert load_bvh(source / "unlabelled.bvh").num_frames == m.num_frames
    with pytest.raises(PrepareError, match=r"its one file was skipped: unlabelled\.bvh: no label"):
        prepare("bvh", source, tmp_path / "cache", progress=False)


def test_missing_parent_folders_are_made_and_only_when_something_is_written(tmp_path):
    source = tmp_path / "ntu"
    source.mkdir()
    write_skeleton(source / "S001C001P001R001A001.skeleton", bodies=1)
    (source / "S001C001P002R001A002.skeleton").write_text("0\n")  # skipped
    out = tmp_path / "runs" / "data" / "cache"
    with pytest.raises(PrepareError):  # nothing to prepare: nothing made
        prepare("ntu120", source, out, persons=2, progress=False)
    assert not (tmp_path / "runs").exists()
    result = prepare("ntu120", source, out, persons=1, progress=False)
    assert result.out == out and (out / "manifest.json").is_file()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match=rf"{blocker / 'a' / 'cache'}: {blocker} is not a folder"):
        prepare("ntu120", source, blocker / "a" / "cache", persons=1, progress=False)
