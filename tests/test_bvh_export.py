"""BVH export of generated motion: the exact rig (helper joints) re-imports within 1 mm at
1, 2 and 5 persons, the plain rig reports its error, real BVH round trips stay exact."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from core.data.bvh import bvh_positions, load_bvh, load_bvh_take, parse_bvh_text
from core.data.synthetic import actions_for, synthesize
from core.export.bvh import (
    bvh_text,
    export_error,
    export_rig,
    helper_joint_name,
    save_bvh,
)
from core.motion import Motion
from core.sampling import MotionSampler
from core.skeleton import NTU25

pytestmark = pytest.mark.usefixtures("one_torch_thread")

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "cmu_two_person"
MM = 1e-3
NTU_HELPERS = {
    helper_joint_name(parent, child)
    for parent, children in {
        "SpineBase": ("SpineMid", "HipLeft", "HipRight"),
        "SpineShoulder": ("Neck", "ShoulderLeft", "ShoulderRight"),
        "WristLeft": ("HandLeft", "ThumbLeft"),
        "WristRight": ("HandRight", "ThumbRight"),
    }.items()
    for child in children
}


def jitter_limbs(motion: Motion, seed: int, sigma: float = 0.2) -> Motion:
    """Generated-like motion: every bone direction gets its own noise each frame (bone
    lengths kept), so the angles between sibling bones change from frame to frame."""
    rng = np.random.default_rng(seed)
    x = motion.joints.astype(np.float64)
    out = x.copy()
    for j in motion.skeleton.topological_order:
        p = motion.skeleton.parents[j]
        if p < 0:
            continue
        bone = x[:, :, j] - x[:, :, p]
        length = np.linalg.norm(bone, axis=-1, keepdims=True)
        d = bone / np.maximum(length, 1e-12) + rng.normal(0.0, sigma, bone.shape)
        out[:, :, j] = out[:, :, p] + length * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return Motion(out.astype(np.float32), motion.skeleton, motion.fps, motion.action)


def reimport_error(paths: list[Path], motion: Motion) -> tuple[float, float]:
    back = load_bvh_take(paths, unit_scale=1.0)
    assert back.skeleton is NTU25 and back.joints.shape == motion.joints.shape
    dist = np.linalg.norm(back.joints.astype(np.float64) - motion.joints, axis=-1)
    return float(dist.max()), float(dist.mean())


@pytest.mark.parametrize("persons", [1, 2, 5])
def test_exact_rig_round_trips_generated_motion_within_a_millimetre(tmp_path, persons):
    sampled = MotionSampler.load_default(persons).sample(0, seed=1)
    jittered = jitter_limbs(synthesize(actions_for(persons)[0], persons,
                                       np.random.default_rng(persons)), seed=persons)  # fmt: skip
    for name, motion in (("sampled", sampled), ("jittered", jittered)):
        paths = save_bvh(motion, tmp_path / f"{name}.bvh")  # the exact rig by default
        worst, _ = reimport_error(paths, motion)
        assert worst <= 1 * MM, f"{name}: {worst * 1000:.3f} mm"
        assert export_error(motion).max_m <= 1 * MM
        plain = save_bvh(motion, tmp_path / f"{name}_plain.bvh", rig="plain")
        reported = export_error(motion, rig="plain")
        assert reported.max_m > 1 * MM  # one rotation per joint cannot follow this motion
        worst, mean = reimport_error(plain, motion)  # the report is what a reader gets
        assert abs(worst - reported.max_m) < 1e-5 and abs(mean - reported.mean_m) < 1e-5
        assert 0 < reported.mean_m < reported.max_m


def test_helper_joints_are_plain_zero_offset_joints_named_for_their_bone():
    motion = jitter_limbs(synthesize("wave", 1, np.random.default_rng(0)), seed=0)
    rig = export_rig(NTU25, "exact")
    assert rig.helpers == len(NTU_HELPERS) == 10
    assert set(rig.skeleton.joint_names[25:]) == NTU_HELPERS
    bvh = parse_bvh_text(bvh_text(motion.joints[0], NTU25, motion.fps))
    assert set(bvh.names) - {n for n in bvh.names if n.endswith("_End")} == (
        set(NTU25.joint_names) | NTU_HELPERS
    )
    every = bvh_positions(bvh)
    for j, name in enumerate(bvh.names):
        if name not in NTU_HELPERS:
            continue
        parent = bvh.names[bvh.parents[j]]
        (child,) = (bvh.names[c] for c, p in enumerate(bvh.parents) if p == j)
        assert name == f"{parent}_to_{child}"
        assert not bvh.offsets[j].any() and len(bvh.channels[j]) == 3
        assert all(c.endswith("rotation") for c in bvh.channels[j])
        np.testing.assert_allclose(every[:, j], every[:, bvh.parents[j]])  # on its parent
    assert export_rig(NTU25, "plain").helpers == 0
    with pytest.raises(ValueError, match="rig must be one of exact, plain"):
        bvh_text(motion.joints[0], NTU25, motion.fps, rig="fancy")


def test_only_true_helper_joints_are_dropped_on_import(tmp_path):
    def text(offset: str) -> str:
        return "\n".join([
            "HIERARCHY", "ROOT a", "{", "OFFSET 0 0 0",
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
            "JOINT a_to_b", "{", f"OFFSET {offset}", "CHANNELS 3 Zrotation Xrotation Yrotation",
            "JOINT b", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
            "End Site", "{", "OFFSET 0 0.5 0", "}", "}", "}", "}",
            "MOTION", "Frames: 2", "Frame Time: 0.04",
            "0 0 0 0 0 0 30 0 0 0 0 0", "0 0 0 0 0 0 45 0 0 0 0 0",
        ]) + "\n"  # fmt: skip

    (tmp_path / "helper.bvh").write_text(text("0 0 0"))
    (tmp_path / "joint.bvh").write_text(text("0 0.5 0"))
    helper = load_bvh(tmp_path / "helper.bvh", unit_scale=1.0)
    assert helper.skeleton.joint_names == ("a", "b") and helper.skeleton.parents == (-1, 0)
    tip = [-np.sin(np.radians(30)), np.cos(np.radians(30)), 0.0]
    np.testing.assert_allclose(helper.joints[0, 0, 1], tip, atol=1e-6)
    joint = load_bvh(tmp_path / "joint.bvh", unit_scale=1.0)
    assert joint.skeleton.joint_names == ("a", "a_to_b", "b")


def require_cmu() -> Path:
    if not CMU.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"real data missing under CI: {CMU} (expected ../shared/data)")
        pytest.skip(f"real data not available: {CMU} is absent (../shared/data)")
    return CMU


def test_real_two_person_bvh_round_trip_stays_exact_with_either_rig(tmp_path):
    folder = require_cmu()
    take = load_bvh_take([folder / "18_01.bvh", folder / "19_01.bvh"])
    take = Motion(take.joints[:, :240], take.skeleton, take.fps)  # two seconds at 120 fps
    for rig in ("exact", "plain"):
        paths = save_bvh(take, tmp_path / f"{rig}.bvh", rig=rig)
        back = load_bvh_take(paths, unit_scale=1.0)
        assert back.skeleton.joint_names == take.skeleton.joint_names
        assert back.skeleton.parents == take.skeleton.parents
        dist = np.linalg.norm(back.joints - take.joints, axis=-1)
        assert dist.max() <= 0.2 * MM, (rig, dist.max())
        assert export_error(take, rig=rig).max_m <= 0.2 * MM
