"""Rotations and rigid transforms in numpy, batched over leading axes.

Conventions: rotation matrices ``(..., 3, 3)``, homogeneous transforms ``(..., 4, 4)`` named ``T_<to>_<from>``,
quaternions ``(..., 4)`` in ROS order ``(x, y, z, w)`` (functions named ``_wxyz`` take or give Blender's order
``(w, x, y, z)``), roll-pitch-yaw as in URDF (fixed axes x, then y, then z:
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``), axis-angle as a rotation vector ``(..., 3)`` (axis times angle, radians).
Every function accepts array-likes and returns float64 arrays; arguments of the wrong shape raise
:class:`~apollo_blender_core.errors.GeometryError` (a ``ValueError``).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from apollo_blender_core.errors import GeometryError

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike
_IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])

__all__ = [
    "axis_angle_to_matrix",
    "continuous_quaternions",
    "invert_transform",
    "make_transform",
    "matrix_to_axis_angle",
    "matrix_to_quaternion",
    "matrix_to_quaternion_wxyz",
    "matrix_to_rpy",
    "pose_matrices",
    "pose_matrix",
    "quaternion_to_matrix",
    "quaternion_wxyz_to_matrix",
    "quaternion_wxyz_to_xyzw",
    "quaternion_xyzw_to_wxyz",
    "rotation_error",
    "rpy_to_matrix",
    "skew",
    "transform_from_xyz_quaternion",
    "transform_from_xyz_rpy",
    "transform_points",
    "transform_to_xyz_quaternion",
    "unit_quaternion_to_matrix",
]


def _as_vectors(value: ArrayLike, length: int, name: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0 or array.shape[-1] != length:
        raise GeometryError(f"{name} must have shape (..., {length}), got {array.shape}")
    return array


def _as_rotations(value: ArrayLike, name: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape[-2:] != (3, 3):
        raise GeometryError(f"{name} must have shape (..., 3, 3), got {array.shape}")
    return array


def skew(v: ArrayLike) -> FloatArray:
    """The cross-product matrix ``[v]x`` of ``v (..., 3)``, shape ``(..., 3, 3)``."""
    vec = _as_vectors(v, 3, "v")
    out = np.zeros((*vec.shape[:-1], 3, 3))
    out[..., 0, 1] = -vec[..., 2]
    out[..., 0, 2] = vec[..., 1]
    out[..., 1, 0] = vec[..., 2]
    out[..., 1, 2] = -vec[..., 0]
    out[..., 2, 0] = -vec[..., 1]
    out[..., 2, 1] = vec[..., 0]
    return out


def rpy_to_matrix(rpy: ArrayLike) -> FloatArray:
    """URDF roll-pitch-yaw ``(..., 3)`` radians -> rotation ``(..., 3, 3)`` = Rz(yaw) Ry(pitch) Rx(roll)."""
    angles = _as_vectors(rpy, 3, "rpy")
    cr, cp, cy = np.cos(angles[..., 0]), np.cos(angles[..., 1]), np.cos(angles[..., 2])
    sr, sp, sy = np.sin(angles[..., 0]), np.sin(angles[..., 1]), np.sin(angles[..., 2])
    out = np.empty((*angles.shape[:-1], 3, 3))
    out[..., 0, 0] = cy * cp
    out[..., 0, 1] = cy * sp * sr - sy * cr
    out[..., 0, 2] = cy * sp * cr + sy * sr
    out[..., 1, 0] = sy * cp
    out[..., 1, 1] = sy * sp * sr + cy * cr
    out[..., 1, 2] = sy * sp * cr - cy * sr
    out[..., 2, 0] = -sp
    out[..., 2, 1] = cp * sr
    out[..., 2, 2] = cp * cr
    return out


def matrix_to_rpy(R: ArrayLike) -> FloatArray:
    """Rotation ``(..., 3, 3)`` -> URDF roll-pitch-yaw ``(..., 3)``; pitch in [-pi/2, pi/2].

    At gimbal lock (|pitch| = pi/2) roll is set to 0 and the whole rotation about z goes into yaw.
    """
    mat = _as_rotations(R, "R")
    sp = np.clip(-mat[..., 2, 0], -1.0, 1.0)
    pitch = np.arcsin(sp)
    cp = np.hypot(mat[..., 0, 0], mat[..., 1, 0])
    locked = cp < 1e-9
    roll = np.where(locked, 0.0, np.arctan2(mat[..., 2, 1], mat[..., 2, 2]))
    yaw = np.where(
        locked,
        np.arctan2(-mat[..., 0, 1], mat[..., 1, 1]),
        np.arctan2(mat[..., 1, 0], mat[..., 0, 0]),
    )
    return np.stack([roll, pitch, yaw], axis=-1)


def _unit_quaternions(value: ArrayLike, name: str, identity: str) -> FloatArray:
    quat = _as_vectors(value, 4, name)
    norm = np.linalg.norm(quat, axis=-1, keepdims=True)
    if np.any(norm < 1e-12) or not np.all(np.isfinite(norm)):
        raise GeometryError(f"{name} contains a zero-length or non-finite quaternion; use {identity} for none")
    unit: FloatArray = quat / norm
    return unit


def _swap_order(quat: FloatArray, w_first: bool) -> FloatArray:
    """``(x, y, z, w)`` -> ``(w, x, y, z)`` when ``w_first``, else the reverse."""
    return np.concatenate([quat[..., 3:], quat[..., :3]] if w_first else [quat[..., 1:], quat[..., :1]], axis=-1)


def quaternion_xyzw_to_wxyz(quaternion_xyzw: ArrayLike) -> FloatArray:
    """ROS order ``(..., 4)`` ``(x, y, z, w)`` -> Blender order ``(w, x, y, z)``, normalised; zero -> error."""
    return _swap_order(_unit_quaternions(quaternion_xyzw, "quaternion_xyzw", "(0, 0, 0, 1)"), w_first=True)


def quaternion_wxyz_to_xyzw(quaternion_wxyz: ArrayLike) -> FloatArray:
    """Blender order ``(..., 4)`` ``(w, x, y, z)`` -> ROS order ``(x, y, z, w)``, normalised; zero -> error."""
    return _swap_order(_unit_quaternions(quaternion_wxyz, "quaternion_wxyz", "(1, 0, 0, 0)"), w_first=False)


def quaternion_to_matrix(quaternion_xyzw: ArrayLike) -> FloatArray:
    """Quaternion ``(..., 4)`` as ``(x, y, z, w)`` -> rotation ``(..., 3, 3)``. Normalised first; zero -> error."""
    return unit_quaternion_to_matrix(_unit_quaternions(quaternion_xyzw, "quaternion_xyzw", "(0, 0, 0, 1)"))


def quaternion_wxyz_to_matrix(quaternion_wxyz: ArrayLike) -> FloatArray:
    """:func:`quaternion_to_matrix` for quaternions ``(..., 4)`` in Blender's order ``(w, x, y, z)``."""
    return unit_quaternion_to_matrix(quaternion_wxyz_to_xyzw(quaternion_wxyz))


def unit_quaternion_to_matrix(quaternion_xyzw: ArrayLike) -> FloatArray:
    """:func:`quaternion_to_matrix` without its checks, for quaternions ``(..., 4)`` known to be unit length (hot
    paths such as TF interpolation); a non-unit input gives a non-rotation, NaN gives NaN."""
    quat = np.asarray(quaternion_xyzw, dtype=np.float64)
    x, y, z, w = np.moveaxis(quat, -1, 0)
    out = np.empty((*quat.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quaternion(R: ArrayLike) -> FloatArray:
    """Rotation ``(..., 3, 3)`` -> unit quaternion ``(..., 4)`` ``(x, y, z, w)`` with ``w >= 0``."""
    mat = _as_rotations(R, "R")
    m00, m11, m22 = mat[..., 0, 0], mat[..., 1, 1], mat[..., 2, 2]
    # Four candidate formulas; each row is stable where its component is the largest (Shepperd's method).
    candidates = np.stack(
        [
            np.stack([1 + m00 - m11 - m22, mat[..., 0, 1] + mat[..., 1, 0], mat[..., 0, 2] + mat[..., 2, 0],
                      mat[..., 2, 1] - mat[..., 1, 2]], axis=-1),
            np.stack([mat[..., 0, 1] + mat[..., 1, 0], 1 - m00 + m11 - m22, mat[..., 1, 2] + mat[..., 2, 1],
                      mat[..., 0, 2] - mat[..., 2, 0]], axis=-1),
            np.stack([mat[..., 0, 2] + mat[..., 2, 0], mat[..., 1, 2] + mat[..., 2, 1], 1 - m00 - m11 + m22,
                      mat[..., 1, 0] - mat[..., 0, 1]], axis=-1),
            np.stack([mat[..., 2, 1] - mat[..., 1, 2], mat[..., 0, 2] - mat[..., 2, 0],
                      mat[..., 1, 0] - mat[..., 0, 1], 1 + m00 + m11 + m22], axis=-1),
        ],
        axis=-2,
    )
    diagonal = np.stack([m00, m11, m22, m00 + m11 + m22], axis=-1)
    best = np.argmax(diagonal, axis=-1)
    quat = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    return np.where(quat[..., 3:4] < 0, -quat, quat)


def matrix_to_quaternion_wxyz(R: ArrayLike) -> FloatArray:
    """:func:`matrix_to_quaternion` in Blender's order: unit quaternion ``(..., 4)`` ``(w, x, y, z)``, ``w >= 0``."""
    return _swap_order(matrix_to_quaternion(R), w_first=True)


def continuous_quaternions(quaternions: ArrayLike, previous: ArrayLike | None = None, *, axis: int = 0
                           ) -> FloatArray:
    """Quaternions ``(..., 4)`` (either order) with signs flipped along the time ``axis`` so that each has a
    non-negative dot product with the one before it, and the first with ``previous`` (the quaternion keyed just
    before them, shape ``(..., 4)`` without the time axis) when given.

    The same rotations; component-wise interpolation (Blender's) then takes the short way between keys instead of
    swinging round from q to -q. Returns a new array.
    """
    quats = _as_vectors(quaternions, 4, "quaternions")
    if quats.ndim < 2 or not -quats.ndim <= axis < quats.ndim or axis % quats.ndim == quats.ndim - 1:
        raise GeometryError(f"quaternions of shape {quats.shape} have no time axis {axis} besides the last "
                            "(components) axis; give (n, ..., 4) with axis=0")
    q = np.moveaxis(quats, axis, 0)
    if q.shape[0] == 0:
        return quats.copy()
    steps = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0.0, -1.0, 1.0)
    first = np.ones(q.shape[1:-1])
    if previous is not None:
        before = np.asarray(previous, dtype=np.float64)
        first = np.where(np.sum(before * q[0], axis=-1) < 0.0, -1.0, 1.0) * first
    signs = np.cumprod(np.concatenate([first[None], steps]), axis=0)
    return np.moveaxis(q * signs[..., None], 0, axis)


def axis_angle_to_matrix(rotvec: ArrayLike) -> FloatArray:
    """Rotation vector ``(..., 3)`` (unit axis times angle, radians) -> rotation ``(..., 3, 3)`` (Rodrigues)."""
    vec = _as_vectors(rotvec, 3, "rotvec")
    angle = np.linalg.norm(vec, axis=-1)
    small = angle < 1e-12
    safe = np.where(small, 1.0, angle)
    K = skew(vec / safe[..., None])
    s = np.where(small, 0.0, np.sin(angle))[..., None, None]
    c = np.where(small, 0.0, 1.0 - np.cos(angle))[..., None, None]
    out: FloatArray = np.eye(3) + s * K + c * (K @ K)
    return out


def matrix_to_axis_angle(R: ArrayLike) -> FloatArray:
    """Rotation ``(..., 3, 3)`` -> rotation vector ``(..., 3)`` with angle in [0, pi] (the matrix logarithm)."""
    quat = matrix_to_quaternion(R)
    vec_norm = np.linalg.norm(quat[..., :3], axis=-1)
    angle = 2.0 * np.arctan2(vec_norm, quat[..., 3])
    # angle / sin(angle / 2), with its limit 2 near zero
    scale = np.where(vec_norm < 1e-12, 2.0, angle / np.where(vec_norm < 1e-12, 1.0, vec_norm))
    out: FloatArray = quat[..., :3] * scale[..., None]
    return out


def rotation_error(R_target: ArrayLike, R_current: ArrayLike) -> FloatArray:
    """Rotation vector ``(..., 3)`` that turns ``R_current`` into ``R_target`` in the world frame."""
    target = np.asarray(R_target, dtype=np.float64)
    current = np.asarray(R_current, dtype=np.float64)
    return matrix_to_axis_angle(target @ np.swapaxes(current, -1, -2))


def make_transform(R: ArrayLike | None = None, t: ArrayLike | None = None) -> FloatArray:
    """Homogeneous transform ``(..., 4, 4)`` from rotation ``(..., 3, 3)`` and translation ``(..., 3)``."""
    rot = np.eye(3) if R is None else np.asarray(R, dtype=np.float64)
    trans = np.zeros(3) if t is None else _as_vectors(t, 3, "t")
    batch = np.broadcast_shapes(rot.shape[:-2], trans.shape[:-1])
    out = np.zeros((*batch, 4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = trans
    out[..., 3, 3] = 1.0
    return out


def pose_matrices(positions: ArrayLike, orientations_xyzw: ArrayLike) -> FloatArray:
    """Transforms ``(..., 4, 4)`` from positions ``(..., 3)`` and quaternions ``(..., 4)`` ``(x, y, z, w)``, read
    as ROS viewers read a message's poses: a zero or non-finite quaternion (an unset orientation) is the identity,
    any other is normalised. (:func:`transform_from_xyz_quaternion` refuses those instead.)"""
    q = np.asarray(orientations_xyzw, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
    unset = ~np.isfinite(norm) | (norm < 1e-12)
    unit = np.where(unset, _IDENTITY_XYZW, q / np.where(unset, 1.0, norm))
    return make_transform(unit_quaternion_to_matrix(unit), positions)


def pose_matrix(position: ArrayLike, orientation_xyzw: ArrayLike) -> FloatArray:
    """One :func:`pose_matrices` transform ``(4, 4)`` from a position ``(3,)`` and a quaternion ``(4,)`` xyzw."""
    return pose_matrices(np.reshape(position, 3), np.reshape(orientation_xyzw, 4))


def transform_from_xyz_rpy(xyz: ArrayLike, rpy: ArrayLike) -> FloatArray:
    """Transform ``(..., 4, 4)`` from a URDF ``<origin xyz rpy>``."""
    return make_transform(rpy_to_matrix(rpy), xyz)


def transform_from_xyz_quaternion(xyz: ArrayLike, quaternion_xyzw: ArrayLike) -> FloatArray:
    """Transform ``(..., 4, 4)`` from a translation and a quaternion ``(x, y, z, w)`` (as in geometry_msgs)."""
    return make_transform(quaternion_to_matrix(quaternion_xyzw), xyz)


def transform_to_xyz_quaternion(T: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Transform ``(..., 4, 4)`` -> ``(xyz (..., 3), quaternion_xyzw (..., 4))``."""
    mat = np.asarray(T, dtype=np.float64)
    return mat[..., :3, 3].copy(), matrix_to_quaternion(mat[..., :3, :3])


def invert_transform(T: ArrayLike) -> FloatArray:
    """Inverse of rigid transforms ``(..., 4, 4)`` (uses the transpose of the rotation)."""
    mat = np.asarray(T, dtype=np.float64)
    if mat.shape[-2:] != (4, 4):
        raise GeometryError(f"T must have shape (..., 4, 4), got {mat.shape}")
    R_t = np.swapaxes(mat[..., :3, :3], -1, -2)
    return make_transform(R_t, -(R_t @ mat[..., :3, 3:4])[..., 0])


def transform_points(T: ArrayLike, points: ArrayLike) -> FloatArray:
    """Apply ``T (..., 4, 4)`` to ``points (..., n, 3)``; returns ``(..., n, 3)``."""
    mat = np.asarray(T, dtype=np.float64)
    pts = _as_vectors(points, 3, "points")
    return pts @ np.swapaxes(mat[..., :3, :3], -1, -2) + mat[..., None, :3, 3]
