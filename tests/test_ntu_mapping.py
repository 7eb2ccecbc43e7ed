"""Mapping BVH rigs onto NTU-25 by joint-name rules (Bandai-Namco and CMU rigs, real files)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from test_bvh import BANDAI, CMU, require

from cli.convert import add_convert_subcommand
from core.data.bvh import load_bvh, load_bvh_take
from core.data.dataset import load_cache
from core.data.ntu_mapping import MappingError, map_motion_to_ntu25, ntu25_mapping, split_name
from core.data.prepare import prepare
from core.motion import Motion
from core.skeleton import NTU25

BANDAI_BOW = BANDAI / "ds1" / "data" / "dataset-1_bow_active_001.bvh"


@pytest.mark.parametrize(
    "name, expected",
    [
        ("mixamorig:LeftForeArm", ("forearm", "Left")),
        ("UpperArm_L", ("upperarm", "Left")),
        ("Hand_R_End", ("hand_end", "Right")),
        ("LThumb", ("thumb", "Left")),
        ("RHipJoint", ("hipjoint", "Right")),
        ("L_Knee", ("knee", "Left")),
        ("lShoulder", ("shoulder", "Left")),
        ("Bip01 R Calf", ("calf", "Right")),
        ("LowerBack", ("lowerback", None)),
        ("RightToeBase", ("toebase", "Right")),
        ("joint_Root", ("root", None)),
        ("Hips", ("hips", None)),
    ],
)
def test_names_are_normalised_and_sided(name, expected):
    assert split_name(name) == expected


def _index(motion: Motion, name: str) -> int:
    return motion.skeleton.joint_names.index(name)


def test_bandai_rig_maps_by_name_and_extrapolates_the_hands():
    source = load_bvh(require(BANDAI_BOW), keep_end_sites=True)
    mapped, mapping = map_motion_to_ntu25(source)
    assert mapped.skeleton is NTU25 and mapped.joints.shape == (1, source.num_frames, 25, 3)
    by_ntu = dict(zip(NTU25.joint_names, mapping.sources, strict=True))
    assert by_ntu["ShoulderLeft"] == "UpperArm_L" and by_ntu["WristRight"] == "Hand_R"
    assert by_ntu["SpineShoulder"] == "Chest" and by_ntu["SpineMid"] == "Spine"
    assert by_ntu["FootLeft"] == "Toes_L" and by_ntu["AnkleLeft"] == "Foot_L"
    # The rig's hand End Sites have zero offset: hands are extrapolated along the forearm.
    assert by_ntu["HandLeft"] == "wrist + 0.3 forearm" and by_ntu["ThumbLeft"].endswith(
        "(no thumb)"
    )
    j, n = source.joints, NTU25.joint_names.index
    np.testing.assert_allclose(
        mapped.joints[..., n("KneeRight"), :], j[..., _index(source, "LowerLeg_R"), :], atol=1e-6
    )
    wrist, elbow = j[..., _index(source, "Hand_L"), :], j[..., _index(source, "LowerArm_L"), :]
    np.testing.assert_allclose(
        mapped.joints[..., n("HandTipLeft"), :], wrist + 0.7 * (wrist - elbow), atol=1e-5
    )


def test_cmu_pair_maps_fingers_from_the_rig_and_keeps_the_handshake():
    pair = load_bvh_take(
        [require(CMU / "18_01.bvh"), CMU / "19_01.bvh"], fps=30, keep_end_sites=True
    )
    mapped, mapping = map_motion_to_ntu25(pair)
    by_ntu = dict(zip(NTU25.joint_names, mapping.sources, strict=True))
    assert by_ntu["HipLeft"] == "LeftUpLeg" and by_ntu["KneeLeft"] == "LeftLeg"
    assert by_ntu["Neck"] == "Neck1"  # CMU's Neck sits on Spine1: the next alias is used
    assert by_ntu["HandTipRight"] == "end site of RightHandIndex1"
    assert by_ntu["ThumbRight"] == "end site of RThumb"
    joints = mapped.joints
    bones = np.linalg.norm(joints - joints[:, :, [max(p, 0) for p in NTU25.parents]], axis=-1)
    assert (bones[..., 1:].mean(axis=(0, 1)) > 0.02).all()  # no joint collapsed on its parent
    hands = NTU25.joint_names.index("HandRight")
    gap = np.linalg.norm(joints[0, :, hands] - joints[1, :, hands], axis=-1)
    assert gap.min() < 0.45  # the performers' right hands meet (handshake)


def test_a_rig_without_knees_is_refused_naming_the_joint():
    names = ["Hips", "Spine", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand",
             "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftFoot",
             "RightUpLeg", "RightFoot"]  # fmt: skip
    parents = [-1, 0, 1, 2, 1, 4, 5, 1, 7, 8, 0, 10, 0, 12]
    with pytest.raises(MappingError, match="no joint for KneeLeft, KneeRight .*LeftUpLeg"):
        ntu25_mapping(names, parents)


def _convert(argv):
    parser = argparse.ArgumentParser()
    add_convert_subcommand(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["convert", *argv])
    return args.func(args)


def test_convert_and_prepare_map_onto_ntu25(tmp_path):
    out = tmp_path / "bow.npz"
    assert _convert([str(require(BANDAI_BOW)), "--to-ntu25", "--out", str(out)]) == 0
    motion = Motion.load_npz(out)
    assert motion.skeleton.joint_names == NTU25.joint_names and motion.joints.shape[2] == 25
    folder = tmp_path / "bvh"
    folder.mkdir()
    for name in ("dataset-1_bow_active_001.bvh", "dataset-1_run_active_001.bvh"):
        (folder / name).write_bytes((BANDAI / "ds1" / "data" / name).read_bytes())
    prepare("bvh", folder, tmp_path / "cache", progress=False, to_ntu25=True)
    dataset = load_cache(tmp_path / "cache")
    assert dataset.skeleton.name == "ntu25" and dataset.class_names == ("bow", "run")
    assert dataset.clips[0].shape[2] == 25


def test_prepare_skips_rigs_the_rules_cannot_map(tmp_path):
    from test_datasets import BVH

    from core.data.prepare import PrepareError

    rows = "\n".join(f"0 90 {i} 0 0 0 {5 * i} 0 0 0 0 0" for i in range(3))
    (tmp_path / "dataset-1_walk_normal_001.bvh").write_text(BVH.format(rows=rows))
    with pytest.raises(PrepareError, match="cannot map the rig onto NTU-25: no joint for"):
        prepare("bvh", tmp_path, tmp_path / "cache", progress=False, to_ntu25=True)
