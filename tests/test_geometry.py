"""`core.geometry` pinned against independent computations (scipy's `Rotation`, `Slerp`,
`np.interp`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation, Slerp

from core.geometry import (
    axis_angle_to_matrix,
    axis_angle_to_quaternion_np,
    axis_rotation,
    euler_to_matrix,
    kabsch_rotation,
    matrix_to_axis_angle,
    matrix_to_euler,
    matrix_to_quaternion,
    matrix_to_rot6d,
    normalize_rot6d,
    quaternion_to_axis_angle,
    quaternion_to_axis_angle_np,
    resample_positions,
    resample_rotations,
    rot6d_to_matrix,
    rotate,
    slerp,
    swing_rotation,
)

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def _rotations(n: int, seed: int = 0) -> Rotation:
    return Rotation.random(n, random_state=seed)


def _wxyz(r: Rotation) -> np.ndarray:
    q = r.as_quat()[:, [3, 0, 1, 2]]  # scipy is (x, y, z, w)
    return np.where(q[:, :1] < 0, -q, q)


def test_torch_conversions_match_scipy() -> None:
    r = _rotations(64)
    m = torch.from_numpy(r.as_matrix())
    rotvec = torch.from_numpy(r.as_rotvec())
    np.testing.assert_allclose(axis_angle_to_matrix(rotvec).numpy(), r.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(matrix_to_quaternion(m).numpy(), _wxyz(r), atol=1e-12)
    np.testing.assert_allclose(matrix_to_axis_angle(m).numpy(), r.as_rotvec(), atol=1e-10)
    q = torch.from_numpy(_wxyz(r))
    np.testing.assert_allclose(quaternion_to_axis_angle(-q).numpy(), r.as_rotvec(), atol=1e-10)


def test_rot6d_is_two_columns_and_gram_schmidt_restores_them() -> None:
    m = torch.from_numpy(_rotations(32, 1).as_matrix())
    six = matrix_to_rot6d(m)
    np.testing.assert_array_equal(six[:, :3].numpy(), m[:, :, 0].numpy())
    np.testing.assert_array_equal(six[:, 3:].numpy(), m[:, :, 1].numpy())
    np.testing.assert_allclose(rot6d_to_matrix(six).numpy(), m.numpy(), atol=1e-12)
    noisy = six * 3.0 + 0.01 * torch.randn(six.shape, generator=torch.Generator().manual_seed(0))
    back = rot6d_to_matrix(normalize_rot6d(noisy)).numpy()
    np.testing.assert_allclose(
        back @ np.swapaxes(back, -1, -2), np.broadcast_to(np.eye(3), back.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(back), 1.0, atol=1e-12)


@pytest.mark.parametrize("axis", "XYZ")
def test_axis_rotation_matches_scipy(axis: str) -> None:
    angles = np.linspace(-4.0, 4.0, 17)
    ref = Rotation.from_euler(axis.lower(), angles[:, None]).as_matrix()
    np.testing.assert_allclose(axis_rotation(axis, angles), ref, atol=1e-15)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_in_any_order_matches_scipy_intrinsic(order: str) -> None:
    rng = np.random.default_rng(2)
    degrees = rng.uniform(-180, 180, (40, 3))
    ref = Rotation.from_euler(order, degrees, degrees=True)  # upper case: intrinsic
    np.testing.assert_allclose(euler_to_matrix(degrees, order), ref.as_matrix(), atol=1e-12)
    back = Rotation.from_matrix(euler_to_matrix(matrix_to_euler(ref.as_matrix(), order), order))
    np.testing.assert_allclose((back * ref.inv()).magnitude(), 0.0, atol=1e-9)
    two = Rotation.from_euler(order[:2], degrees[:, :2], degrees=True).as_matrix()
    np.testing.assert_allclose(euler_to_matrix(degrees[:, :2], order[:2]), two, atol=1e-12)
    np.testing.assert_array_equal(euler_to_matrix(np.zeros((2, 0)), ""), np.stack([np.eye(3)] * 2))


def test_numpy_quaternions_and_slerp_match_scipy() -> None:
    r0, r1 = _rotations(30, 3), _rotations(30, 4)
    q0 = axis_angle_to_quaternion_np(r0.as_rotvec())
    np.testing.assert_allclose(np.where(q0[:, :1] < 0, -q0, q0), _wxyz(r0), atol=1e-12)
    np.testing.assert_allclose(quaternion_to_axis_angle_np(-q0), r0.as_rotvec(), atol=1e-10)
    np.testing.assert_array_equal(axis_angle_to_quaternion_np(np.zeros((1, 3))), [[1, 0, 0, 0]])
    q1 = axis_angle_to_quaternion_np(r1.as_rotvec())
    w = np.random.default_rng(5).uniform(0, 1, 30)
    mine = Rotation.from_quat(slerp(q0, q1, w)[:, [1, 2, 3, 0]])
    for k in range(30):
        pair = Rotation.concatenate([r0[k], r1[k]])
        ref = Slerp([0.0, 1.0], pair)([w[k]])
        assert (mine[k] * ref.inv()).magnitude()[0] < 1e-9


def test_swing_is_the_smallest_rotation_between_directions() -> None:
    rng = np.random.default_rng(6)
    a = rng.standard_normal((50, 3))
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    b = rng.standard_normal((50, 3))
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    angle = np.arctan2(np.linalg.norm(axis, axis=-1), np.sum(a * b, axis=-1))
    ref = Rotation.from_rotvec(axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle[:, None])
    np.testing.assert_allclose(swing_rotation(a, b), ref.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(swing_rotation(a[0], b), Rotation.from_rotvec(
        np.cross(a[0], b) / np.linalg.norm(np.cross(a[0], b), axis=-1, keepdims=True)
        * np.arccos(np.clip(b @ a[0], -1, 1))[:, None]).as_matrix(), atol=1e-10)  # fmt: skip
    for one in (a[:3], a[0]):  # opposite directions: a half turn taking a to -a
        r = swing_rotation(one, -a[:3] if one.ndim == 2 else -a[:1])
        np.testing.assert_allclose(rotate(r, one), -a[:3] if one.ndim == 2 else -a[:1], atol=1e-12)
        np.testing.assert_allclose(Rotation.from_matrix(r).magnitude(), np.pi, atol=1e-9)


def test_kabsch_matches_scipy_align_vectors() -> None:
    rng = np.random.default_rng(7)
    rest = rng.standard_normal((4, 3))
    truth = _rotations(10, 8)
    current = np.einsum("tij,cj->tci", truth.as_matrix(), rest) + 1e-3 * rng.standard_normal(
        (10, 4, 3)
    )
    got = kabsch_rotation(rest, current)
    for t in range(10):
        ref, _ = Rotation.align_vectors(current[t], rest)
        np.testing.assert_allclose(got[t], ref.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(got), 1.0, atol=1e-12)


def test_rotate_is_a_matrix_vector_product() -> None:
    r = _rotations(5, 9).as_matrix()
    v = np.random.default_rng(9).standard_normal((5, 3))
    np.testing.assert_allclose(rotate(r, v), (r @ v[:, :, None])[..., 0], atol=1e-15)
    np.testing.assert_allclose(rotate(r[0], v), v @ r[0].T, atol=1e-15)


def test_resample_positions_is_np_interp_on_the_time_grid() -> None:
    joints = np.random.default_rng(10).standard_normal((2, 31, 4, 3))
    out = resample_positions(joints, 30.0, 24.0)
    times = np.arange(out.shape[1]) / 24.0
    assert out.shape[1] == 25 and times[-1] <= 30 / 30.0
    ref = np.apply_along_axis(lambda x: np.interp(times, np.arange(31) / 30.0, x), 1, joints)
    np.testing.assert_allclose(out, ref, atol=1e-12)
    assert resample_positions(joints, 30.0, 30.0) is joints
    with pytest.raises(ValueError, match="fps must be a positive number"):
        resample_positions(joints, 30.0, 0.0)


def test_resample_rotations_matches_scipy_slerp_and_keeps_exact_frames() -> None:
    r = _rotations(31 * 2, 11)
    axis_angle = r.as_rotvec().reshape(31, 2, 3)
    trans = np.random.default_rng(11).standard_normal((31, 3))
    out, moved = resample_rotations(axis_angle, trans, 30.0, 24.0)
    times = np.arange(out.shape[0]) / 24.0
    assert out.shape == (25, 2, 3) and moved.shape == (25, 3)
    for j in range(2):
        ref = Slerp(np.arange(31) / 30.0, Rotation.from_rotvec(axis_angle[:, j]))(times)
        np.testing.assert_allclose(
            (Rotation.from_rotvec(out[:, j]) * ref.inv()).magnitude(), 0, atol=1e-9
        )
    ref_t = np.stack([np.interp(times, np.arange(31) / 30.0, trans[:, k]) for k in range(3)], -1)
    np.testing.assert_allclose(moved, ref_t, atol=1e-12)
    exact, _ = resample_rotations(axis_angle, trans, 30.0, 10.0)  # every third frame
    np.testing.assert_array_equal(exact, axis_angle[::3])
    same, _ = resample_rotations(axis_angle, trans, 30.0, 30.0)
    np.testing.assert_array_equal(same, axis_angle)
    assert same is not axis_angle
