"""The rotation library against scipy's Rotation: quaternion <-> matrix in both component orders (ROS x, y, z, w and
Blender w, x, y, z), batched over leading axes, near half turns, and the sign-continuity pass."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from apollo_blender_core.errors import ApolloBlenderError, GeometryError
from apollo_blender_core.model.transforms import (
    continuous_quaternions,
    matrix_to_quaternion,
    matrix_to_quaternion_wxyz,
    pose_matrices,
    pose_matrix,
    quaternion_to_matrix,
    quaternion_wxyz_to_matrix,
    quaternion_wxyz_to_xyzw,
    quaternion_xyzw_to_wxyz,
    transform_from_xyz_quaternion,
)

RNG = np.random.default_rng(20240607)


def _rotations() -> Rotation:
    """Random rotations plus the hard cases: identity, exact and near half turns (about the coordinate axes and
    about random axes), where the matrix trace is close to -1 and the quaternion's w close to 0."""
    axes = np.vstack([np.eye(3), RNG.normal(size=(40, 3))])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.full(3, np.pi), np.pi - np.geomspace(1e-12, 1e-2, 40)])
    half_turns = Rotation.from_rotvec(axes * angles[:, None])
    return Rotation.concatenate([Rotation.random(500, random_state=1), half_turns, Rotation.identity(2)])


def _same_up_to_sign(a: np.ndarray, b: np.ndarray) -> None:
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(a, b * sign, atol=1e-12)


def test_matrix_to_quaternion_matches_scipy_in_both_orders() -> None:
    rotations = _rotations()
    R = rotations.as_matrix()
    xyzw = matrix_to_quaternion(R)
    _same_up_to_sign(xyzw, rotations.as_quat())
    assert np.all(xyzw[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(xyzw, axis=1), 1.0, atol=1e-15)
    wxyz = matrix_to_quaternion_wxyz(R)
    _same_up_to_sign(wxyz, rotations.as_quat(scalar_first=True))
    np.testing.assert_array_equal(wxyz, np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1))


def test_quaternion_to_matrix_matches_scipy_in_both_orders() -> None:
    rotations = _rotations()
    expected = rotations.as_matrix()
    scale = RNG.uniform(0.1, 10.0, size=(len(rotations), 1))  # normalised first
    np.testing.assert_allclose(quaternion_to_matrix(rotations.as_quat() * scale), expected, atol=1e-12)
    np.testing.assert_allclose(quaternion_wxyz_to_matrix(rotations.as_quat(scalar_first=True) * scale), expected,
                               atol=1e-12)
    # -q is the same rotation
    np.testing.assert_allclose(quaternion_to_matrix(-rotations.as_quat()), expected, atol=1e-12)


def test_round_trips_near_half_turns() -> None:
    R = _rotations().as_matrix()
    np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-12)
    np.testing.assert_allclose(quaternion_wxyz_to_matrix(matrix_to_quaternion_wxyz(R)), R, atol=1e-12)


def test_leading_axes_are_kept() -> None:
    rotations = Rotation.random(5 * 7, random_state=2)
    R = rotations.as_matrix().reshape(5, 7, 3, 3)
    wxyz = matrix_to_quaternion_wxyz(R)
    assert wxyz.shape == (5, 7, 4)
    _same_up_to_sign(wxyz.reshape(-1, 4), rotations.as_quat(scalar_first=True))
    assert quaternion_wxyz_to_matrix(wxyz).shape == (5, 7, 3, 3)
    assert matrix_to_quaternion(R[0, 0]).shape == (4,)


def test_order_swaps_normalise_and_invert_each_other() -> None:
    xyzw = RNG.normal(size=(3, 6, 4))
    wxyz = quaternion_xyzw_to_wxyz(xyzw)
    unit = xyzw / np.linalg.norm(xyzw, axis=-1, keepdims=True)
    np.testing.assert_allclose(wxyz[..., 0], unit[..., 3])
    np.testing.assert_allclose(wxyz[..., 1:], unit[..., :3])
    np.testing.assert_allclose(quaternion_wxyz_to_xyzw(wxyz), unit, atol=1e-15)
    np.testing.assert_allclose(quaternion_xyzw_to_wxyz([0, 0, 0, 2]), [1, 0, 0, 0])


def _flipped(q: np.ndarray) -> np.ndarray:
    """``q (time, ..., 4)`` with random signs, and a sign flip between the first two of every instance."""
    signs = np.where(RNG.random(q.shape[:-1]) < 0.5, -1.0, 1.0)
    signs[0] = 1.0
    signs[1] = np.where(np.sum(q[1] * q[0], axis=-1) < 0, 1.0, -1.0)
    return q * signs[..., None]


def test_continuity_removes_every_sign_flip_and_keeps_the_rotations() -> None:
    # a smooth motion sampled coarsely enough that neighbours are far apart, but less than a half turn
    times = np.linspace(0.0, 1.0, 60)
    rotations = Rotation.from_rotvec(np.outer(times, [0.3, -1.2, 2.0]) * 4.0)
    raw = _flipped(rotations.as_quat(scalar_first=True))
    assert np.any(np.sum(raw[1:] * raw[:-1], axis=-1) < 0)
    fixed = continuous_quaternions(raw)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=-1) >= 0)
    np.testing.assert_allclose(np.abs(fixed), np.abs(raw))  # only signs change
    back = Rotation.from_quat(fixed, scalar_first=True)
    assert np.all((back * rotations.inv()).magnitude() < 1e-9)  # the same rotations
    np.testing.assert_allclose(fixed[0], raw[0])  # the first one is kept without ``previous``


def test_continuity_works_in_either_order_per_instance_and_after_a_previous_key() -> None:
    q = Rotation.random(40 * 3, random_state=3).as_quat().reshape(40, 3, 4)  # (time, instance, xyzw)
    raw = _flipped(q)
    fixed = continuous_quaternions(raw)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=-1) >= 0)
    np.testing.assert_allclose(np.abs(fixed), np.abs(raw))
    # time along axis 1 gives the same
    along_1 = continuous_quaternions(np.swapaxes(raw, 0, 1), axis=1)
    np.testing.assert_array_equal(along_1, np.swapaxes(fixed, 0, 1))
    # the first key joins the one keyed before it
    previous = -fixed[0]
    joined = continuous_quaternions(raw, previous)
    assert np.all(np.sum(joined[0] * previous, axis=-1) >= 0)
    np.testing.assert_array_equal(joined, -fixed)


def test_continuity_of_nothing_and_of_one() -> None:
    assert continuous_quaternions(np.zeros((0, 4))).shape == (0, 4)
    one = np.array([[0.0, 0.0, 0.0, -1.0]])
    np.testing.assert_array_equal(continuous_quaternions(one), one)
    np.testing.assert_array_equal(continuous_quaternions(one, previous=[0, 0, 0, 1]), -one)


def test_bad_arguments_raise_geometry_errors() -> None:
    with pytest.raises(GeometryError, match=r"R must have shape \(\.\.\., 3, 3\), got \(4, 4\)") as caught:
        matrix_to_quaternion(np.eye(4))
    assert isinstance(caught.value, ApolloBlenderError) and isinstance(caught.value, ValueError)
    with pytest.raises(GeometryError, match=r"quaternion_wxyz contains a zero-length.*\(1, 0, 0, 0\)"):
        quaternion_wxyz_to_matrix([[1, 0, 0, 0], [0, 0, 0, 0]])
    with pytest.raises(GeometryError, match="non-finite"):
        quaternion_to_matrix([np.nan, 0, 0, 1])
    with pytest.raises(GeometryError, match=r"quaternion_xyzw must have shape \(\.\.\., 4\), got \(3,\)"):
        quaternion_xyzw_to_wxyz([0, 0, 1])
    with pytest.raises(GeometryError, match="no time axis"):
        continuous_quaternions([0, 0, 0, 1])
    with pytest.raises(GeometryError, match="no time axis -1"):
        continuous_quaternions(np.zeros((3, 4)), axis=-1)


def test_pose_matrices_read_message_poses_leniently_in_any_batch_shape() -> None:
    rotations = Rotation.random(6, random_state=4)
    positions = RNG.normal(size=(2, 3, 3))
    quats = rotations.as_quat().reshape(2, 3, 4) * 3.0  # not normalised, as publishers send them
    T = pose_matrices(positions, quats)
    assert T.shape == (2, 3, 4, 4)
    np.testing.assert_allclose(T, transform_from_xyz_quaternion(positions, quats / 3.0), atol=1e-12)
    # an unset orientation (all zeros) or a broken one (NaN, inf) is the identity, as in RViz
    odd = pose_matrices(np.zeros((3, 3)), [[0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 1]])
    np.testing.assert_array_equal(odd, np.broadcast_to(np.eye(4), (3, 4, 4)))
    np.testing.assert_allclose(pose_matrix([1, 2, 3], [0, 0, 0, 2]), transform_from_xyz_quaternion([1, 2, 3],
                                                                                                   [0, 0, 0, 1]))
