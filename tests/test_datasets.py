"""Dataset loaders and the prepared cache, on small fixture files written here from the
published layouts (NTU .skeleton text, AMASS .npz + BABEL JSON, HumanAct12 pickle, the
assumed GTA Combat .npz, BVH)."""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from cli.prepare import add_prepare_subcommand
from core.data.amass import (
    BabelSegment,
    SMPLSequence,
    amass_features,
    load_rest_joints,
    read_amass_npz,
    read_babel_json,
    resample_smpl,
    resolve_feat_path,
    segment_frames,
    top_categories,
)
from core.data.cache import (
    MANIFEST,
    CacheError,
    load_cache_motions,
    read_manifest,
    recover_interrupted_swap,
)
from core.data.dataset import load_cache, load_dataset
from core.data.gta import GTA22, GTA_RELEASE_ORDER, gta_motion, read_gta_sample
from core.data.humanact12 import (
    HUMANACT12_CLASSES,
    PickleRefusedError,
    action_pickle_clips,
    read_action_pickle,
    restricted_loads,
)
from core.data.ntu import (
    CROSS_SUBJECT_TRAIN,
    NTU_ACTION_NAMES,
    NTU_SUBSETS,
    NTUError,
    fill_gaps,
    gaussian_smooth,
    ntu_split,
    parse_sample_name,
    parse_skeleton_text,
    read_missing_list,
    sequence_to_motion,
)
from core.data.prepare import PrepareError, prepare
from core.data.windows import WindowSampler
from core.geometry import UP_AXIS_TO_Y_UP, axis_angle_to_matrix, rot6d_to_matrix
from core.representations import joints_to_limbs
from core.skeleton import NTU25, SMPL24, adjacency_from_edges, coarsening_pyramid

# --- NTU fixtures ------------------------------------------------------------------------------


def body_joints(offset, frame: int) -> np.ndarray:
    """A recognisable (25, 3) pose: NTU-25 joints spread around ``offset``, moving with time."""
    j = np.arange(25, dtype=np.float64)
    pose = np.stack([0.01 * j, 0.04 * j - 0.5, 0.002 * j], axis=1)
    return pose + np.asarray(offset, dtype=np.float64) + np.array([0.01 * frame, 0.0, 0.02 * frame])


def ntu_text(frames: list[list[tuple[str, np.ndarray]]]) -> str:
    """Text of a .skeleton file; ``frames[f]`` lists ``(bodyID, joints (25, 3))``."""
    out = [str(len(frames))]
    for bodies in frames:
        out.append(str(len(bodies)))
        for body_id, joints in bodies:
            out.append(f"{body_id} 0 1 2 1 2 0 0.01 -0.02 2")
            out.append("25")
            for x, y, z in joints:
                out.append(
                    f"{float(x)!r} {float(y)!r} {float(z)!r} 250.5 200.25 960.0 540.0 0.9 0.1 0.2 0.3 2"
                )
    return "\n".join(out) + "\n"


GAP = range(3, 8)  # frames 3..7: a 5-frame gap of body B


def two_body_frames(frames: int = 12, b_offset=(1.0, 0.0, 3.0)) -> list:
    out = []
    for f in range(frames):
        bodies = [("72057594037931101", body_joints((-1.0, 0.0, 3.0), f))]
        if f not in GAP:
            bodies.append(("72057594037931555", body_joints(b_offset, f)))
        if f == 5:  # a spurious body seen once
            bodies.append(("72057594037999999", body_joints((0.0, 0.5, 4.0), f)))
        out.append(bodies)
    return out


def test_ntu_two_bodies_and_a_five_frame_gap_interpolated_linearly():
    seq = parse_skeleton_text(ntu_text(two_body_frames()), "fixture.skeleton")
    assert seq.num_frames == 12 and len(seq.bodies) == 3
    assert [b.num_detected for b in seq.bodies] == [12, 7, 1]
    motion = sequence_to_motion(seq, persons=2, smooth_sigma=None)
    assert motion.joints.shape == (2, 12, 25, 3) and motion.skeleton is NTU25 and motion.fps == 30
    np.testing.assert_allclose(motion.joints[0, 4], body_joints((-1, 0, 3), 4), rtol=0, atol=1e-6)
    before, after = body_joints((1, 0, 3), 2), body_joints((1, 0, 3), 8)
    for k, f in enumerate(GAP, start=1):  # whole gap, linear between frames 2 and 8
        expected = before + (after - before) * k / 6
        np.testing.assert_allclose(motion.joints[1, f], expected, rtol=0, atol=1e-6)
    # one person: the most detected body
    one = sequence_to_motion(seq, persons=1, smooth_sigma=None)
    np.testing.assert_allclose(one.joints[0], motion.joints[0])


def test_ntu_leading_and_trailing_gaps_hold_the_nearest_valid_frame():
    joints = np.arange(6 * 2 * 3, dtype=np.float64).reshape(6, 2, 3)
    detected = np.array([False, False, True, False, True, False])
    filled = fill_gaps(joints, detected)
    np.testing.assert_array_equal(filled[0], joints[2])
    np.testing.assert_array_equal(filled[1], joints[2])
    np.testing.assert_array_equal(filled[3], (joints[2] + joints[4]) / 2)
    np.testing.assert_array_equal(filled[5], joints[4])


def test_ntu_gaussian_smoothing_keeps_ramps_and_softens_steps():
    t = np.arange(40, dtype=np.float64)[:, None]
    np.testing.assert_allclose(gaussian_smooth(2 * t + 1, 3.0)[12:-12], (2 * t + 1)[12:-12])
    step = (t >= 20).astype(np.float64)
    smooth = gaussian_smooth(step, 3.0)
    assert 0.4 < smooth[19, 0] < 0.5 < smooth[20, 0] < 0.6
    assert smooth[0, 0] == 0 and smooth[-1, 0] == pytest.approx(1)


def test_ntu_malformed_line_raises_with_file_and_line():
    lines = ntu_text(two_body_frames(3)).split("\n")
    lines[5] = "0.1 0.2 oops 1 2 3 4 5 6 7 8 2"  # joint 2 of frame 1, body 1 (line 6)
    with pytest.raises(NTUError, match=r"bad\.skeleton: line 6: .*joint values.*'oops'"):
        parse_skeleton_text("\n".join(lines), "bad.skeleton")
    lines = ntu_text(two_body_frames(3)).split("\n")
    lines[3] = "24"
    with pytest.raises(NTUError, match=r"line 4: expected the joint count 25 .* found 24"):
        parse_skeleton_text("\n".join(lines), "bad.skeleton")
    text = ntu_text(two_body_frames(3))
    with pytest.raises(
        NTUError, match=r"line 164: expected 12 values for joint 23 .* found 2 values"
    ):
        parse_skeleton_text(text[:-200], "cut.skeleton")  # cut inside a line
    cut = "\n".join(text.split("\n")[:-4])  # the last three joint lines are gone
    with pytest.raises(
        NTUError, match=r"line 164: expected 12 values for joint 23 .* found end of file"
    ):
        parse_skeleton_text(cut, "cut.skeleton")
    with pytest.raises(NTUError, match=r"line 1: expected the frame count"):
        parse_skeleton_text("twelve\n")
    lines = text.split("\n")
    lines[4] = "nan 0 0 1 2 3 4 5 6 7 8 2"
    with pytest.raises(NTUError, match=r"line 5: expected finite x y z"):
        parse_skeleton_text("\n".join(lines))
    with pytest.raises(NTUError, match=r"line 168: expected end of file after 3 frames"):
        parse_skeleton_text(text + "\n1\n")


def test_ntu_sample_names_splits_and_subsets():
    name = parse_sample_name("some/dir/S017C003P008R002A061.skeleton")
    assert (name.setup, name.camera, name.performer, name.replication, name.action) == (
        17,
        3,
        8,
        2,
        61,
    )
    assert str(name) == "S017C003P008R002A061"
    with pytest.raises(NTUError, match="SsssCcccPpppRrrrAaaa"):
        parse_sample_name("S17C3P8R2A61")
    assert ntu_split(name, "xsub") == "train" and 8 in CROSS_SUBJECT_TRAIN
    assert ntu_split(parse_sample_name("S001C001P003R001A001"), "xsub") == "test"
    assert ntu_split(name, "xset") == "test"  # odd setup
    assert ntu_split(name, "xview") == "train"  # camera 3
    one, two, thirteen = NTU_SUBSETS["1p"], NTU_SUBSETS["2p"], NTU_SUBSETS["ntu13"]
    assert (len(one.actions), len(two.actions), len(thirteen.actions)) == (94, 26, 13)
    assert len(NTU_ACTION_NAMES) == 120
    # A1–A49 → 1–49, A61–A105 → 50–94; A50–A60 → 1–11, A106–A120 → 12–26 (1-based)
    assert one.label_of(49) + 1 == 49 and one.label_of(61) + 1 == 50 and one.label_of(105) + 1 == 94
    assert one.label_of(50) is None and two.label_of(1) is None
    assert (
        two.label_of(60) + 1 == 11 and two.label_of(106) + 1 == 12 and two.label_of(120) + 1 == 26
    )
    assert thirteen.class_names[0] == "A006 pickup" and thirteen.actions[-1] == 102


def write_ntu_folder(folder: Path) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    files = {
        "train_a1": "S001C001P001R001A001",  # performer 1: cross-subject train
        "train_a2": "S001C002P002R001A002",
        "train_a2b": "S002C002P004R001A002",
        "test_a1": "S001C001P003R001A001",  # performer 3: test
        "missing": "S001C003P001R002A001",
        "bad": "S001C001P005R001A003",
        "two_person": "S001C001P001R001A050",
    }
    paths = {}
    for key, name in files.items():
        frames = two_body_frames(10 + len(paths))
        if key == "train_a2b":  # a second clip of class A2, persons far apart
            frames = two_body_frames(9, b_offset=(3.0, 0.0, 3.0))
        text = ntu_text(frames)
        if key == "bad":
            lines = text.split("\n")
            lines[7] = "1 2 3"
            text = "\n".join(lines)
        if key == "missing":
            text = "0\n"
        paths[key] = folder / f"{name}.skeleton"
        paths[key].write_text(text)
    (folder / "NTU_RGBD120_samples_with_missing_skeletons.txt").write_text(
        "# samples with missing skeletons\nS001C003P001R002A001\n\n"
    )
    return paths


def test_prepare_ntu_round_trip_missing_list_and_bad_files(tmp_path):
    paths = write_ntu_folder(tmp_path / "ntu")
    out = tmp_path / "cache"
    result = prepare("ntu120", tmp_path / "ntu", out, persons=1, smooth_sigma=0, progress=False)
    skipped = {Path(s.path).name: s.reason for s in result.skipped}
    assert set(skipped) == {paths["missing"].name, paths["bad"].name}
    assert "missing-skeleton list" in skipped[paths["missing"].name]
    assert "line 8" in skipped[paths["bad"].name]
    manifest = read_manifest(out)
    assert manifest["classes"] == list(NTU_SUBSETS["1p"].class_names)
    assert manifest["splits"]["train"]["clips"] == 3 and manifest["splits"]["test"]["clips"] == 1
    assert manifest["skeleton"]["name"] == "ntu25" and manifest["representation"] == "limbs"
    digest = hashlib.sha256(paths["train_a1"].read_bytes()).hexdigest()
    assert manifest["source_files"][paths["train_a1"].name] == digest
    assert paths["two_person"].name not in manifest["source_files"]  # another subset

    train = load_cache(out)
    assert train.skeleton is NTU25 and train.persons == 1 and len(train) == 3
    assert (
        train.labels.tolist() == [0, 1, 1] and train.metadata["names"][0] == "S001C001P001R001A001"
    )
    motion = sequence_to_motion(
        parse_skeleton_text(paths["train_a1"].read_text()), 1, smooth_sigma=None
    )
    expected = joints_to_limbs(torch.from_numpy(motion.joints), NTU25)
    torch.testing.assert_close(train.clips[0], expected.tensor)
    torch.testing.assert_close(train.metadata["origins"][0], expected.origin)
    test = load_dataset(f"{out}:test", persons=1)
    assert len(test) == 1 and test.class_names == train.class_names
    with pytest.raises(ValueError, match="pass --persons 1"):
        load_dataset(str(out), persons=2)
    with pytest.raises(CacheError, match="no split 'val'; splits are test, train"):
        load_dataset(f"{out}:val", persons=1)
    with pytest.raises(CacheError, match="not a prepared cache"):
        load_dataset(str(tmp_path / "ntu"), persons=1)
    with pytest.raises(ValueError, match="unknown dataset 'ntu'"):
        load_dataset("ntu", persons=1)
    motions = load_cache_motions(out, "train")
    np.testing.assert_allclose(motions[0].joints, motion.joints)
    assert motions[0].action == "A001 drink water"


def test_prepare_command_lists_skipped_files(tmp_path, capsys):
    write_ntu_folder(tmp_path / "ntu")
    parser = argparse.ArgumentParser()
    add_prepare_subcommand(parser.add_subparsers())
    args = parser.parse_args(["prepare", "--dataset", "ntu120", "--source", str(tmp_path / "ntu"),
                              "--out", str(tmp_path / "c"), "--persons", "1", "--split", "xview",
                              "--no-progress"])  # fmt: skip
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "ntu120-1p" in out and "skipped 2 file(s):" in out
    assert "S001C001P005R001A003.skeleton: " in out and "missing-skeleton list" in out
    splits = read_manifest(tmp_path / "c")["splits"]
    assert splits["test"]["clips"] == 2 and splits["train"]["clips"] == 2  # camera 1 → test


def test_interrupted_prepare_leaves_the_previous_cache(tmp_path, monkeypatch):
    write_ntu_folder(tmp_path / "ntu")
    out = tmp_path / "cache"
    prepare("ntu120", tmp_path / "ntu", out, persons=1, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    import core.data.ntu as ntu

    real, calls = ntu.read_skeleton, []

    def interrupted(path):
        calls.append(path)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(path)

    monkeypatch.setattr(ntu, "read_skeleton", interrupted)
    with pytest.raises(KeyboardInterrupt):
        prepare("ntu120", tmp_path / "ntu", out, persons=1, smooth_sigma=0, progress=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache", "ntu"]  # no temp folder left
    # a crash between the two renames of the swap: the backup is put back
    os.replace(out, tmp_path / ".cache.previous")
    with pytest.raises(CacheError, match="interrupted prepare"):
        load_cache(out)
    assert recover_interrupted_swap(out) and len(load_cache(out)) == 3
    # a folder that is not a cache is never replaced
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(CacheError, match="not a prepared cache"):
        prepare("ntu120", tmp_path / "ntu", tmp_path / "mine", persons=1, progress=False)


def test_window_sampler_on_a_cache_sqrt_classes_and_person_permutation(tmp_path):
    write_ntu_folder(tmp_path / "ntu")
    out = tmp_path / "cache2p"
    prepare("ntu120", tmp_path / "ntu", out, persons=2, subset="all", split="none",
            smooth_sigma=0, progress=False)  # fmt: skip
    ds = load_dataset(str(out), persons=2)
    counts = ds.class_counts()
    assert counts[0] == 2 and counts[1] == 2 and counts[49] == 1  # A1, A2, A50
    frames = 8
    plain = WindowSampler(ds, frames=frames, seed=1, permute_persons=False)
    batch, _ = plain.sample(64)
    assert batch.shape == (64, 2, frames, 25, 3)
    assert (batch[:, 0, :, 0, 0] < 0).all()  # person 0 (left of the camera) stays first
    mixed = WindowSampler(ds, frames=frames, seed=1, sqrt_class_sampling=True)
    batch, labels = mixed.sample(3000)
    first_left = (batch[:, 0, :, 0, 0] < 0).all(1).float().mean().item()
    assert 0.44 < first_left < 0.56
    # class weight ∝ sqrt(n_c): A1 and A2 (2 clips each) √2, A50 (1 clip) 1
    share = (labels == 49).float().mean().item()
    assert abs(share - 1 / (1 + 2 * math.sqrt(2))) < 0.03


# --- AMASS / BABEL ----------------------------------------------------------------------------


def rotation_x(angle: float) -> np.ndarray:
    return np.array([angle, 0.0, 0.0])


def write_amass(path: Path, frames: int, fps: float, knee_rate: float = 0.01) -> np.ndarray:
    """SMPL-H poses: the body stands Z up (root +90° about X), the left knee bends linearly."""
    poses = np.zeros((frames, 156))
    poses[:, 0:3] = rotation_x(math.pi / 2)
    poses[:, 4 * 3] = knee_rate * np.arange(frames)  # left_knee about X
    poses[:, 70:] = 0.3  # hand values, dropped by the truncation to SMPL
    trans = np.stack([np.full(frames, 1.0), 2.0 + 0.01 * np.arange(frames),
                      np.full(frames, 0.9)], axis=1)  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, poses=poses, trans=trans, mocap_framerate=np.float64(fps), betas=np.zeros(16),
             gender=np.array("neutral"))  # fmt: skip
    return trans


def test_amass_resampled_to_30_fps_and_rotated_to_y_up(tmp_path):
    trans = write_amass(tmp_path / "a.npz", frames=61, fps=60.0)
    seq = read_amass_npz(tmp_path / "a.npz")
    assert seq.poses.shape == (61, 72) and seq.fps == 60
    assert (seq.poses[:, 66:] == 0).all()  # SMPL-H hands → SMPL's 6 zeros
    half = resample_smpl(seq, 30.0)
    assert half.num_frames == 31 and half.fps == 30
    np.testing.assert_array_equal(half.poses, seq.poses[::2])
    np.testing.assert_allclose(half.trans, trans[::2])
    # a non-integer ratio: slerp keeps the linear knee angle
    write_amass(tmp_path / "b.npz", frames=51, fps=50.0)
    resampled = resample_smpl(read_amass_npz(tmp_path / "b.npz"), 30.0)
    assert resampled.num_frames == 31
    np.testing.assert_allclose(resampled.poses[:, 12], 0.01 * np.arange(31) * 50 / 30, atol=1e-9)
    rest = load_rest_joints()
    rep, joints, origin = amass_features(half, rest)
    assert rep.shape == (31, 25, 6) and joints.shape == (31, 24, 3)
    # Z up → Y up: the root rotation becomes the identity, the body stands along +Y
    root_rot = rot6d_to_matrix(torch.from_numpy(rep[:, 0].astype(np.float64)))
    torch.testing.assert_close(root_rot, torch.eye(3, dtype=torch.float64).expand(31, 3, 3),
                               atol=1e-6, rtol=0)  # fmt: skip
    np.testing.assert_allclose(joints[:, 15] - joints[:, 0], np.broadcast_to(rest[15] - rest[0], (31, 3)),
                               atol=1e-5)  # fmt: skip
    world_root = (half.trans + rest[0]) @ UP_AXIS_TO_Y_UP["z"].T
    np.testing.assert_allclose(joints[:, 0], world_root, atol=1e-5)
    np.testing.assert_allclose(world_root[:, [0, 2]] - world_root[:, [0, 2]].mean(0),
                               rep[:, 24, [0, 2]], atol=1e-5)  # fmt: skip
    np.testing.assert_allclose(rep[:, 24, 1], world_root[:, 1], atol=1e-6)
    np.testing.assert_allclose(joints[:, 0], rep[:, 24, :3] + origin, atol=1e-5)
    # the knee rotation survives as the local 6D of joint 4
    knee = rot6d_to_matrix(torch.from_numpy(rep[:, 4].astype(np.float64)))
    expected = axis_angle_to_matrix(torch.from_numpy(half.poses[:, 12:15]))
    torch.testing.assert_close(knee, expected, atol=1e-6, rtol=0)


def write_babel(folder: Path) -> None:
    write_amass(folder / "amass" / "CMU" / "01" / "01_01_poses.npz", frames=120, fps=60.0)
    write_amass(folder / "amass" / "CMU" / "02" / "02_01_poses.npz", frames=90, fps=120.0)
    labels = {
        "11": {
            "babel_sid": 11, "url": "", "feat_p": "CMU/CMU/01/01_01_poses.npz", "dur": 2.0,
            "seq_ann": {"mul_act": True, "labels": [{"act_cat": ["walk", "sit"]}]},
            "frame_ann": {"mul_act": True, "labels": [
                {"raw_label": "walk", "act_cat": ["walk"], "start_t": 0.0, "end_t": 1.0},
                {"raw_label": "sit", "act_cat": ["sit", "walk"], "start_t": 1.0, "end_t": 1.5},
                {"raw_label": "wave", "act_cat": ["wave"], "start_t": 0.2, "end_t": 0.4},
            ]},
        },
        "12": {
            "babel_sid": 12, "url": "", "feat_p": "CMU/CMU/02/02_01_poses.npz", "dur": 0.75,
            "seq_ann": {"labels": [{"act_cat": ["walk"]}]}, "frame_ann": None,
        },
        "13": {
            "babel_sid": 13, "feat_p": "CMU/CMU/03/missing_poses.npz", "dur": 1.0,
            "seq_ann": {"labels": [{"act_cat": ["sit"]}]}, "frame_ann": None,
        },
    }  # fmt: skip
    (folder / "train.json").write_text(json.dumps(labels))
    (folder / "categories.txt").write_text("# BABEL subset\nwalk\nsit\n")


def test_babel_segments_cut_at_the_right_frames(tmp_path):
    write_babel(tmp_path)
    seqs = read_babel_json(tmp_path / "train.json")
    assert [len(s.segments) for s in seqs] == [3, 1, 1]
    assert seqs[1].segments[0] == BabelSegment(0.0, 0.75, ("walk",))
    assert segment_frames(seqs[0].segments[1], 30.0, 60) == (30, 45)
    assert top_categories(seqs, 2) == ("walk", "sit")
    found = resolve_feat_path(seqs[0].feat_p, tmp_path / "amass")
    assert found == tmp_path / "amass" / "CMU" / "01" / "01_01_poses.npz"

    out = tmp_path / "cache"
    result = prepare("babel", tmp_path, out, amass=str(tmp_path / "amass"),
                     categories=str(tmp_path / "categories.txt"), progress=False)  # fmt: skip
    assert [s.path.endswith("#13") for s in result.skipped] == [True]
    ds = load_cache(out)
    assert ds.class_names == ("walk", "sit") and ds.representation == "rot6d"
    assert ds.vertices == 25 and ds.channels == 6 and ds.skeleton.name == "smpl24"
    names = ds.metadata["names"]
    assert names == ["11/0/walk", "11/1/sit", "12/0/walk"]
    assert [c.shape[1] for c in ds.clips] == [30, 15, 23]  # 0–1 s, 1–1.5 s at 30 fps; 90 @120 → 23
    assert ds.labels.tolist() == [0, 1, 0]
    full = resample_smpl(read_amass_npz(found), 30.0)
    rep, _, _ = amass_features(
        SMPLSequence(full.poses[30:45], full.trans[30:45], 30.0), load_rest_joints()
    )
    torch.testing.assert_close(ds.clips[1][0], torch.from_numpy(rep))
    assert ds.metadata["graph_edges"][-1] == [24, 0] and len(ds.metadata["rest_joints"]) == 24
    manifest = read_manifest(out)
    assert set(manifest["source_files"]) >= {"train.json", "categories.txt"}
    motions = load_cache_motions(out)
    assert motions[0].joints.shape == (1, 30, 24, 3) and motions[0].skeleton is SMPL24


# --- HumanAct12 / NTU-13 pickles --------------------------------------------------------------


def action_pickle(clips: int = 3, y_down: bool = True) -> dict:
    rest = load_rest_joints()
    poses, joints3d = [], []
    for i in range(clips):
        t = 5 + i
        p = np.zeros((t, 72), dtype=np.float32)
        if y_down:
            p[:, 0] = math.pi  # camera space, Y down: the body hangs upside down
        p[:, 17 * 3 + 2] = 0.1 * np.arange(t)
        j = np.broadcast_to(rest - rest[0] + np.array([0, 0, 3.0]), (t, 24, 3)).copy()
        if y_down:
            j = j * np.array([1, -1, -1]) + np.array([0, 0, 6.0])
        poses.append(p)
        joints3d.append(j.astype(np.float32))
    return {"poses": poses, "joints3D": joints3d, "y": [np.int64(i % 12) for i in range(clips)]}


class _Exploit:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_humanact12_pickle_needs_trust_and_refuses_code(tmp_path):
    path = tmp_path / "humanact12poses.pkl"
    path.write_bytes(pickle.dumps(action_pickle(), protocol=4))
    with pytest.raises(PickleRefusedError, match="can run code.*trust_pickle=True"):
        read_action_pickle(path)
    data = read_action_pickle(path, trust_pickle=True)
    assert len(data["poses"]) == 3 and data["poses"][1].shape == (6, 72)
    for protocol in (0, 2, 5):  # numpy arrays pickle through other globals per protocol
        again = restricted_loads(pickle.dumps(action_pickle(), protocol=protocol))
        np.testing.assert_array_equal(again["joints3D"][2], data["joints3D"][2])
    clips = list(action_pickle_clips(data))
    rest = load_rest_joints()
    for i, rep, joints, _, label in clips:
        assert rep.shape == (5 + i, 25, 6) and label == i
        # detected Y down → flipped: the head is above the pelvis again
        np.testing.assert_allclose(joints[:, 15] - joints[:, 0], np.broadcast_to(rest[15] - rest[0], joints[:, 0].shape), atol=1e-5)  # fmt: skip
        root = rot6d_to_matrix(torch.from_numpy(rep[:, 0].astype(np.float64)))
        torch.testing.assert_close(root, torch.eye(3, dtype=torch.float64).expand_as(root),
                                   atol=1e-6, rtol=0)  # fmt: skip

    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pkl"
    evil.write_bytes(pickle.dumps({"poses": [_Exploit(marker)], "joints3D": [], "y": []}))
    with pytest.raises(PickleRefusedError, match=r"refused to load global (posix|os)\.system"):
        read_action_pickle(evil, trust_pickle=True)
    assert not marker.exists()
    with pytest.raises(PickleRefusedError, match="builtins.eval"):
        restricted_loads(b"cbuiltins\neval\n(S'1+1'\ntR.")

    with pytest.raises(PickleRefusedError, match="--trust-pickle"):
        prepare("humanact12", path, tmp_path / "c", progress=False)
    with pytest.raises(PrepareError, match="name the pickle file itself"):
        prepare("humanact12", tmp_path, tmp_path / "c", trust_pickle=True, progress=False)
    prepare("humanact12", path, tmp_path / "c", trust_pickle=True, progress=False)
    ds = load_cache(tmp_path / "c")
    assert ds.class_names == HUMANACT12_CLASSES and len(ds) == 3 and ds.channels == 6


# --- GTA Combat ----------------------------------------------------------------------------------


def gta_pose(offset) -> np.ndarray:
    """A standing GTA-IM-order body, Z up (GTA-V's world)."""
    z = {"head_top": 1.75, "head_center": 1.65, "neck": 1.5, "spine0": 1.4, "spine1": 1.3,
         "spine2": 1.2, "spine3": 1.1, "spine4": 1.0}  # fmt: skip
    out = np.zeros((22, 3))
    for i, name in enumerate(GTA_RELEASE_ORDER):
        side = -1.0 if name.startswith("right") else 1.0
        if name in z:
            out[i] = (0, 0, z[name])
        elif "clavicle" in name or "shoulder" in name or "elbow" in name or "wrist" in name:
            reach = {"clavicle": 0.1, "shoulder": 0.2, "elbow": 0.45, "wrist": 0.7}
            out[i] = (side * next(v for k, v in reach.items() if k in name), 0, 1.45)
        else:
            height = {"hip": 0.95, "knee": 0.5, "ankle": 0.08}
            out[i] = (side * 0.1, 0, next(v for k, v in height.items() if k in name))
    return out + np.asarray(offset)


def test_gta_skeleton_and_assumed_sample_layout(tmp_path):
    assert GTA22.num_joints == 22 and GTA22.joint_names[0] == "spine4"
    assert [len(lv.kept) for lv in coarsening_pyramid(adjacency_from_edges(22, GTA22.bones))] == [
        10,
        4,
        1,
    ]
    assert GTA22.joint_names[GTA22.parents[GTA22.index("head_top")]] == "head_center"
    folder = tmp_path / "gta"
    (folder / "train").mkdir(parents=True)
    (folder / "test").mkdir()
    t = 7
    for k, (sub, persons, label) in enumerate(
        [("train", 2, "punch"), ("train", 2, "kick"), ("test", 2, "punch"), ("train", 3, "kick")]
    ):
        joints = np.stack(
            [np.stack([gta_pose((p, 0.01 * f, 0)) for f in range(t)]) for p in range(persons)]
        )
        np.savez(folder / sub / f"s{k}.npz", joints=joints, label=np.array(label))
    (folder / "train" / "odd.pkl").write_bytes(
        pickle.dumps({"joints": np.zeros((2, 3, 22, 3)), "label": 0})
    )
    joints, label, fps = read_gta_sample(folder / "train" / "s0.npz")
    assert joints.shape == (2, t, 22, 3) and label == "punch" and fps == 30
    motion = gta_motion(joints, fps, label)
    assert motion.metadata["up_axis"] == "z"
    np.testing.assert_allclose(motion.joints[0, 0, 0], [0, 1.0, 0], atol=1e-6)  # spine4, Y up
    np.testing.assert_allclose(motion.joints[..., GTA22.index("head_top"), :],
                               joints[..., GTA_RELEASE_ORDER.index("head_top"), :] @ UP_AXIS_TO_Y_UP["z"].T, atol=1e-6)  # fmt: skip
    result = prepare("gta", folder, tmp_path / "c", persons=2, progress=False)
    reasons = {Path(s.path).name: s.reason for s in result.skipped}
    assert "3 persons" in reasons["s3.npz"] and "trust_pickle" in reasons["odd.pkl"]
    train, test = load_cache(tmp_path / "c", "train"), load_cache(tmp_path / "c", "test")
    assert train.class_names == ("kick", "punch") and len(train) == 2 and len(test) == 1
    assert train.skeleton == GTA22 and train.clips[0].shape == (2, t, 22, 3)
    with pytest.raises(PrepareError, match="--persons 2..5"):
        prepare("gta", folder, tmp_path / "d", progress=False)


# --- BVH -----------------------------------------------------------------------------------------

BVH = """HIERARCHY
ROOT Hips
{{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{{
\t\tOFFSET 0 50 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{{
\t\t\tOFFSET 0 50 0
\t\t}}
\t}}
\tJOINT Leg
\t{{
\t\tOFFSET 10 -80 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{{
\t\t\tOFFSET 0 -5 0
\t\t}}
\t}}
}}
MOTION
Frames: 3
Frame Time: 0.0333333
{rows}
"""


def test_prepare_bvh_folder_with_labels_from_file_names(tmp_path):
    rows = "\n".join(f"0 90 {i} 0 0 0 {5 * i} 0 0 0 0 0" for i in range(3))
    for name in ("dataset-1_walk_normal_001.bvh", "dataset-1_run_happy_002.bvh",
                 "dataset-1_walk_angry_003.bvh"):  # fmt: skip
        (tmp_path / name).write_text(BVH.format(rows=rows))
    (tmp_path / "dataset-1_jump_normal_004.bvh").write_text("HIERARCHY\nROOT\n")
    result = prepare("bvh", tmp_path, tmp_path / "c", progress=False)
    assert [Path(s.path).name for s in result.skipped] == ["dataset-1_jump_normal_004.bvh"]
    ds = load_cache(tmp_path / "c")
    assert ds.class_names == ("run", "walk") and ds.labels.tolist() == [0, 1, 1]
    assert ds.skeleton.num_joints == 3 and ds.clips[0].shape == (1, 3, 3, 3)
    assert read_manifest(tmp_path / "c")["fps"] == pytest.approx(30.0, rel=1e-4)
    assert (tmp_path / "c" / MANIFEST).is_file()


def test_missing_list_parsing(tmp_path):
    f = tmp_path / "missing.txt"
    f.write_text("S001C002P005R002A008\nS001C002P006R001A008.skeleton  # comment\n\n")
    assert read_missing_list(f) == {"S001C002P005R002A008", "S001C002P006R001A008"}
    f.write_text("S001C002P005R002A008\nnot a name\n")
    with pytest.raises(NTUError, match="line 2"):
        read_missing_list(f)


def test_prepare_bvh_holds_out_a_test_pattern_and_drops_rare_actions(tmp_path):
    rows = "\n".join(f"0 90 {i} 0 0 0 {5 * i} 0 0 0 0 0" for i in range(3))
    names = [f"dataset-1_walk_{s}_001.bvh" for s in ("normal", "happy", "old")]
    names += ["dataset-1_run_normal_001.bvh", "dataset-1_run_happy_001.bvh"]
    names += ["dataset-1_kick_normal_001.bvh"]
    for name in names:
        (tmp_path / name).write_text(BVH.format(rows=rows))
    result = prepare("bvh", tmp_path, tmp_path / "c", progress=False,
                     test_pattern="_(happy)_", min_clips=2)  # fmt: skip
    assert [Path(s.path).name for s in result.skipped] == ["dataset-1_kick_normal_001.bvh"]
    assert "fewer than --min-clips 2" in result.skipped[0].reason
    train, test = load_cache(tmp_path / "c", "train"), load_cache(tmp_path / "c", "test")
    assert train.class_names == test.class_names == ("run", "walk")
    assert sorted(train.labels.tolist()) == [0, 1, 1] and sorted(test.labels.tolist()) == [0, 1]
    manifest = read_manifest(tmp_path / "c")
    assert manifest["options"]["test_pattern"] == "_(happy)_"
    with pytest.raises(PrepareError, match="--test-pattern"):
        prepare("bvh", tmp_path, tmp_path / "d", progress=False, test_pattern="(")


def _train_and_sample(cache: Path, persons: int, out: Path):
    """One training iteration on a prepared cache, then a clip from the saved model."""
    from toy_data import SMALL_D_WIDTHS, small_generator_config

    from core.sampling import MotionSampler
    from core.training import Trainer, TrainingConfig

    dataset = load_dataset(str(cache), persons)
    config = TrainingConfig(iterations=1, batch_size=4, log_every=1)
    Trainer(dataset, out, config, generator_config=small_generator_config(dataset),
            discriminator_widths=SMALL_D_WIDTHS).run()  # fmt: skip
    sampler = MotionSampler.load(out / "model.safetensors")
    return dataset, sampler.sample(dataset.class_names[0], seed=0)


def test_a_6d_cache_trains_and_samples_joints(tmp_path):
    path = tmp_path / "humanact12poses.pkl"
    path.write_bytes(pickle.dumps(action_pickle(), protocol=4))
    prepare("humanact12", path, tmp_path / "c", trust_pickle=True, progress=False)
    dataset, motion = _train_and_sample(tmp_path / "c", 1, tmp_path / "run")
    assert dataset.representation == "rot6d" and dataset.vertices == 25
    assert motion.joints.shape == (1, 16, 24, 3) and np.isfinite(motion.joints).all()
    bones = np.linalg.norm(
        motion.joints - motion.joints[:, :, [max(p, 0) for p in SMPL24.parents]], axis=-1
    )
    rest = load_rest_joints()
    expected = np.linalg.norm(rest - rest[[max(p, 0) for p in SMPL24.parents]], axis=-1)
    np.testing.assert_allclose(bones[0, 0], expected, atol=1e-4)  # FK keeps the rest skeleton


def test_a_bvh_cache_trains_and_samples_on_its_rig(tmp_path):
    from test_bvh import BANDAI, require

    folder = tmp_path / "bvh"
    folder.mkdir()
    for name in ("dataset-1_bow_active_001.bvh", "dataset-1_run_active_001.bvh"):
        (folder / name).write_bytes(require(BANDAI / "ds1" / "data" / name).read_bytes())
    prepare("bvh", folder, tmp_path / "c", progress=False)
    dataset, motion = _train_and_sample(tmp_path / "c", 1, tmp_path / "run")
    assert motion.skeleton.joint_names == dataset.skeleton.joint_names
    assert motion.joints.shape == (1, 16, 21, 3) and motion.action == "bow"


# --- the registry of data sources ------------------------------------------------------------


def test_every_reader_registers_its_source_in_its_own_module() -> None:
    from core.data.sources import registered_sources

    sources = registered_sources()
    owners = {
        "ntu120": "core.data.ntu",
        "babel": "core.data.amass",
        "humanact12": "core.data.humanact12",
        "gta": "core.data.gta",
        "bvh": "core.data.bvh.source",
        "synthetic": "core.data.synthetic",
    }
    assert set(sources) == set(owners)
    for name, module in owners.items():
        source = sources[name]
        function = source.adapter or source.loader
        assert function.__module__ == module, name
        assert source.description
    assert sources["synthetic"].adapter is None and sources["synthetic"].loader is not None
    assert all(sources[n].adapter is not None for n in owners if n != "synthetic")


def test_unknown_source_names_list_the_registered_ones(tmp_path) -> None:
    from core.data.sources import UnknownSourceError, get_source

    with pytest.raises(UnknownSourceError, match="unknown data source 'nope'.*ntu120.*synthetic"):
        get_source("nope")
    with pytest.raises(PrepareError, match="unknown dataset 'nope'; expected one of ntu120, babel"):
        prepare("nope", tmp_path, tmp_path / "out", progress=False)
    with pytest.raises(ValueError, match="'bvh' is read from a prepared cache.*synthetic"):
        load_dataset("bvh", 1)


def test_prepare_flags_come_from_the_declared_options() -> None:
    import argparse

    from cli.prepare import add_prepare_subcommand
    from core.data.prepare import preparable_sources

    root = argparse.ArgumentParser()
    parser = add_prepare_subcommand(root.add_subparsers())
    flags = {a.dest: a for a in parser._actions}
    groups = {g.title: [a.dest for a in g._group_actions] for g in parser._action_groups}
    for name, source in preparable_sources().items():
        for option in source.options:
            action = flags[option.name]
            assert option.flag in action.option_strings
            assert action.default == (False if option.type is bool else option.default)
            assert any(name in title.split(", ") and option.name in dests
                       for title, dests in groups.items() if title)  # fmt: skip
    assert flags["dataset"].choices == ("ntu120", "babel", "humanact12", "gta", "bvh")
    assert "babel: resample to this rate" in flags["fps"].help
    assert "bvh: resample to this rate" in flags["fps"].help
    args = root.parse_args(["prepare", "--dataset", "bvh", "--source", "s", "--out", "o",
                            "--min-clips", "3", "--to-ntu25", "--fps", "24"])  # fmt: skip
    assert (args.min_clips, args.to_ntu25, args.fps, args.labels) == (3, True, 24.0, "filename")
