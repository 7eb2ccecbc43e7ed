import numpy as np
import torch

from core.geometry import (
    axis_angle_to_matrix,
    forward_kinematics,
    matrix_to_axis_angle,
    matrix_to_rot6d,
    rot6d_to_matrix,
)
from core.motion import Motion
from core.representations import (
    joints_to_limbs,
    limbs_to_joints,
    rest_offsets_from_joints,
    rot6d_translation_to_joints,
)
from core.skeleton import NTU25, SMPL24


def random_rotations(shape, generator, scale=1.0):
    return axis_angle_to_matrix(torch.randn(*shape, 3, generator=generator) * scale)


def fk_motion(persons=2, frames=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    offsets = torch.randn(25, 3, generator=g) * 0.2
    rots = random_rotations((persons, frames, 25), g, 0.5)
    root = torch.randn(persons, frames, 3, generator=g)
    return forward_kinematics(rots, offsets, root, NTU25), offsets


def test_limbs_round_trip():
    joints, _ = fk_motion()
    rep = joints_to_limbs(joints, NTU25)
    assert rep.tensor.shape == (2, 12, 25, 3)
    lengths = rep.bone_lengths[:, None, 1:]
    np.testing.assert_allclose(
        rep.tensor[..., 1:, :].norm(dim=-1),
        (lengths / (lengths + 1e-4)).expand(2, 12, 24),
        rtol=1e-5,
    )
    # root is centred on the mean over all frames and persons
    np.testing.assert_allclose(rep.tensor[..., 0, :].reshape(-1, 3).mean(0), 0.0, atol=1e-5)
    back = limbs_to_joints(rep.tensor, rep.bone_lengths, NTU25, rep.origin)
    assert (back - joints).abs().max() <= 1e-5


def test_limb_vectors_are_child_minus_parent_directions():
    joints, _ = fk_motion(persons=1, frames=3)
    rep = joints_to_limbs(joints, NTU25)
    head, neck = NTU25.index("Head"), NTU25.index("Neck")
    v = joints[0, 1, head] - joints[0, 1, neck]
    np.testing.assert_allclose(rep.tensor[0, 1, head], v / (v.norm() + 1e-4), atol=1e-6)
    np.testing.assert_allclose(rep.bone_lengths[0, head], v.norm(), rtol=1e-5)


def test_rotation_conversions_round_trip():
    g = torch.Generator().manual_seed(1)
    mats = random_rotations((500,), g, 1.5).double()
    assert (rot6d_to_matrix(matrix_to_rot6d(mats)) - mats).abs().max() <= 1e-5
    aa = matrix_to_axis_angle(mats)
    assert (axis_angle_to_matrix(aa) - mats).abs().max() <= 1e-5
    # axis-angle → matrix → axis-angle for angles below π
    aa = torch.randn(500, 3, generator=g, dtype=torch.float64)
    aa = aa / aa.norm(dim=-1, keepdim=True) * torch.rand(500, 1, generator=g) * 3.0
    assert (matrix_to_axis_angle(axis_angle_to_matrix(aa)) - aa).abs().max() <= 1e-5
    # rotation by π/2 about z sends x to y
    r = axis_angle_to_matrix(torch.tensor([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(r @ torch.tensor([1.0, 0, 0]), [0, 1, 0], atol=1e-6)


def test_forward_kinematics_identity_gives_rest_pose():
    rest = torch.randn(24, 3)
    rest[0] = 0
    offsets = rest_offsets_from_joints(rest, SMPL24)
    eye = torch.eye(3).expand(2, 24, 3, 3)
    joints = forward_kinematics(eye, offsets, torch.zeros(2, 3), SMPL24)
    np.testing.assert_allclose(joints[1], rest, atol=1e-6)


def test_forward_kinematics_rotates_children_about_parent():
    rest = torch.zeros(24, 3)
    rest[SMPL24.index("left_hip")] = torch.tensor([0.1, -0.1, 0.0])
    rest[SMPL24.index("left_knee")] = torch.tensor([0.1, -0.5, 0.0])
    offsets = rest_offsets_from_joints(rest, SMPL24)
    rots = torch.eye(3).repeat(24, 1, 1)
    hip = SMPL24.index("left_hip")
    rots[hip] = axis_angle_to_matrix(torch.tensor([np.pi / 2, 0.0, 0.0]))  # about +x
    joints = forward_kinematics(rots, offsets, torch.zeros(3), SMPL24)
    # the knee (0.4 m below the hip, -y) turns about +x onto -z (right-hand rule)
    np.testing.assert_allclose(joints[SMPL24.index("left_knee")], [0.1, -0.1, -0.4], atol=1e-6)


def test_rot6d_translation_to_joints():
    g = torch.Generator().manual_seed(2)
    rots = random_rotations((5, 24), g)
    offsets = torch.randn(24, 3, generator=g)
    trans = torch.randn(5, 3, generator=g)
    tensor = torch.cat(
        [matrix_to_rot6d(rots), torch.cat([trans, torch.zeros(5, 3)], -1)[:, None]], 1
    )
    expected = forward_kinematics(rots, offsets, trans, SMPL24)
    assert (rot6d_translation_to_joints(tensor, offsets, SMPL24) - expected).abs().max() < 1e-5


def test_motion_npz_round_trip(tmp_path):
    joints, _ = fk_motion()
    m = Motion(joints.numpy(), NTU25, fps=30.0, action="wave", seed=7)
    m.save_npz(tmp_path / "m.npz")
    back = Motion.load_npz(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.joints, m.joints)
    assert (back.skeleton, back.action, back.seed, back.fps) == (NTU25, "wave", 7, 30.0)
    with np.load(tmp_path / "m.npz") as data:
        assert set(data.files) >= {"joints", "fps", "joint_names", "parents", "action", "seed"}
        assert data["joints"].dtype == np.float32
