"""The maths behind the Blender primitives (pure numpy): per-instance poses and visibility keys.

Every primitive kind has one unit mesh (:mod:`apollo_blender_core.planning.unit_meshes`, re-exported here), shared by
all objects of that kind; an instance is placed by an object location, a rotation quaternion and a per-axis scale.
This module computes those three arrays in bulk, so the Blender layer only writes them into F-curves.

Conventions: metres; quaternions are returned in Blender's order ``(w, x, y, z)`` (``_wxyz`` suffix), unlike the
ROS ``(x, y, z, w)`` order used elsewhere; rpy is URDF's fixed-axis roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch)
Rx(roll)``. Conversions between quaternions and matrices, and the sign-continuity pass, come from
:mod:`apollo_blender_core.model.transforms` (import them from there under their own names).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import GeometryError
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz
from apollo_blender_core.planning.unit_meshes import (
    ARROW_HEAD_LENGTH,
    ARROW_HEAD_RADIUS,
    ARROW_SHAFT_RADIUS,
    UNIT_PRIMITIVES,
    UnitPrimitive,
    unit_arrow,
    unit_cone,
    unit_cube,
    unit_cylinder,
    unit_primitive,
    unit_sphere,
)

__all__ = [
    "ARROW_HEAD_LENGTH", "ARROW_HEAD_RADIUS", "ARROW_SHAFT_RADIUS", "UNIT_PRIMITIVES", "ArrowPoses", "InstancePoses",
    "UnitPrimitive", "arrow_poses", "box_poses", "compose_quaternions_wxyz", "exact_frame_visibility",
    "quaternion_wxyz_from_rpy", "quaternion_wxyz_z_to", "redundant_key_mask",
    "segment_poses", "sphere_poses", "trail_reveal", "triad_axis_rotations_wxyz", "triad_poses", "unit_arrow",
    "unit_cone", "unit_cube", "unit_cylinder", "unit_primitive", "unit_sphere", "visibility_runs",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# A segment shorter than this has no direction: it keeps the identity rotation.
_MIN_LENGTH_M = 1e-12


def _as_points(value: ArrayLike, name: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise GeometryError(f"{name} must have shape (..., 3) (metres), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise GeometryError(f"{name} contains NaN or infinite values; give finite coordinates in metres")
    return array


# --- rotations -------------------------------------------------------------------------------------------------


def quaternion_wxyz_from_rpy(rpy: ArrayLike) -> FloatArray:
    """``rpy (..., 3)`` radians (URDF fixed-axis roll, pitch, yaw) -> unit quaternions ``(..., 4)`` (w, x, y, z)."""
    angles = _as_points(rpy, "rpy")
    half = 0.5 * angles
    cr, cp, cy = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    sr, sp, sy = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quaternion_wxyz_z_to(direction: ArrayLike) -> FloatArray:
    """Shortest rotation taking +z onto ``direction (..., 3)`` -> ``(..., 4)`` (w, x, y, z).

    Zero vectors give the identity; a direction opposite to +z a half turn about x.
    """
    d = _as_points(direction, "direction")
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    unit = np.divide(d, length, out=np.zeros_like(d), where=length > _MIN_LENGTH_M)
    unit[(length[..., 0] <= _MIN_LENGTH_M)] = (0.0, 0.0, 1.0)
    # q = (1 + z.u, z x u) normalised; z x u = (-u_y, u_x, 0). Opposite to +z: a half turn about x.
    w = 1.0 + unit[..., 2]
    q = np.stack([w, -unit[..., 1], unit[..., 0], np.zeros_like(w)], axis=-1)
    opposite = w < 1e-9
    q[opposite] = (0.0, 1.0, 0.0, 0.0)
    out: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


# --- poses of instances ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InstancePoses:
    """Object channels of unit-mesh instances: ``location``, ``rotation_wxyz``, ``scale`` (..., 3/4/3)."""

    location: FloatArray
    rotation_wxyz: FloatArray
    scale: FloatArray


def _broadcast_scalar(value: ArrayLike, shape: tuple[int, ...], name: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    try:
        out = np.broadcast_to(array, shape)
    except ValueError:
        raise GeometryError(f"{name} of shape {array.shape} does not broadcast to {shape}") from None
    if np.any(out < 0) or not np.all(np.isfinite(out)):
        raise GeometryError(f"{name} must be finite and >= 0 (metres), got values in [{out.min()}, {out.max()}]")
    return np.array(out)


def segment_poses(starts: ArrayLike, ends: ArrayLike, radius: ArrayLike = 0.01) -> InstancePoses:
    """Place the unit cylinder along segments.

    Args:
        starts, ends: ``(..., 3)`` metres.
        radius: scalar or ``(...)`` metres.

    Returns:
        location at the midpoints, rotation taking +z to ``end - start``, scale ``(r, r, length)``.
    """
    s = _as_points(starts, "starts")
    e = _as_points(ends, "ends")
    if s.shape != e.shape:
        raise GeometryError(f"starts {s.shape} and ends {e.shape} must have the same shape")
    r = _broadcast_scalar(radius, s.shape[:-1], "radius")
    d = e - s
    length = np.linalg.norm(d, axis=-1)
    scale = np.stack([r, r, length], axis=-1)
    return InstancePoses(0.5 * (s + e), quaternion_wxyz_z_to(d), scale)


def box_poses(centers: ArrayLike, rpy: ArrayLike, lwh: ArrayLike) -> InstancePoses:
    """Place the unit cube: ``centers (..., 3)`` m, ``rpy (..., 3)`` rad, ``lwh (..., 3)`` edge lengths in m."""
    c = _as_points(centers, "centers")
    q = quaternion_wxyz_from_rpy(np.broadcast_to(np.asarray(rpy, dtype=np.float64), c.shape))
    size = _as_points(np.broadcast_to(np.asarray(lwh, dtype=np.float64), c.shape), "lwh")
    if np.any(size < 0):
        raise GeometryError(f"lwh (edge lengths) must be >= 0 metres, got minimum {size.min()}")
    return InstancePoses(c, q, np.array(size))


def sphere_poses(centers: ArrayLike, radius: ArrayLike = 0.05) -> InstancePoses:
    """Place the unit sphere: ``centers (..., 3)`` m, ``radius`` scalar, ``(...)`` or ``(..., 3)`` radii in m."""
    c = _as_points(centers, "centers")
    r = np.asarray(radius, dtype=np.float64)
    if r.ndim == 0 or r.shape == c.shape[:-1]:
        r = r[..., None]
    scale = _broadcast_scalar(r, c.shape, "radius")
    identity = np.zeros((*c.shape[:-1], 4))
    identity[..., 0] = 1.0
    return InstancePoses(c, identity, scale)


@dataclass(frozen=True)
class ArrowPoses:
    """An arrow as two instances: a cylinder shaft and a cone head."""

    shaft: InstancePoses
    head: InstancePoses


def arrow_poses(
    starts: ArrayLike,
    ends: ArrayLike,
    shaft_diameter: ArrayLike = 0.02,
    head_diameter: ArrayLike = 0.04,
    head_length: ArrayLike | None = None,
) -> ArrowPoses:
    """Split arrows from ``starts`` to ``ends`` ``(..., 3)`` m into a shaft and a head (RViz's two-point form).

    ``head_length`` defaults to 0.23 of the arrow's length and is clamped to the length, so a short arrow is all
    head.
    """
    s = _as_points(starts, "starts")
    e = _as_points(ends, "ends")
    if s.shape != e.shape:
        raise GeometryError(f"starts {s.shape} and ends {e.shape} must have the same shape")
    d = e - s
    length = np.linalg.norm(d, axis=-1)
    if head_length is None:
        head = 0.23 * length
    else:
        head = np.minimum(_broadcast_scalar(head_length, length.shape, "head_length"), length)
    shaft_r = 0.5 * _broadcast_scalar(shaft_diameter, length.shape, "shaft_diameter")
    head_r = 0.5 * _broadcast_scalar(head_diameter, length.shape, "head_diameter")
    unit = np.divide(d, length[..., None], out=np.zeros_like(d), where=length[..., None] > _MIN_LENGTH_M)
    q = quaternion_wxyz_z_to(d)
    shaft_end = e - unit * head[..., None]
    shaft = InstancePoses(0.5 * (s + shaft_end), q, np.stack([shaft_r, shaft_r, length - head], axis=-1))
    head_poses = InstancePoses(shaft_end, q.copy(), np.stack([head_r, head_r, head], axis=-1))
    return ArrowPoses(shaft, head_poses)


def triad_axis_rotations_wxyz() -> FloatArray:
    """``(3, 4)`` rotations (w, x, y, z) taking the unit arrow (+z) onto the frame's x, y and z axes."""
    return quaternion_wxyz_z_to(np.eye(3))


def compose_quaternions_wxyz(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a * b`` of ``(..., 4)`` (w, x, y, z) arrays (rotate by b, then by a)."""
    p = np.asarray(a, dtype=np.float64)
    q = np.asarray(b, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def triad_poses(T_world_frame: ArrayLike, size: float = 0.1) -> InstancePoses:
    """Three unit-arrow instances per frame pose: ``T_world_frame (..., 4, 4)`` -> channels of shape ``(..., 3, k)``.

    Axis ``i`` of the result is the arrow drawn along the frame's axis ``i`` (x red, y green, z blue by convention).
    """
    T = np.asarray(T_world_frame, dtype=np.float64)
    if T.shape[-2:] != (4, 4):
        raise GeometryError(f"T_world_frame must have shape (..., 4, 4), got {T.shape}")
    if size <= 0:
        raise GeometryError(f"triad size must be > 0 metres, got {size}")
    q_frame = matrix_to_quaternion_wxyz(T[..., :3, :3])
    q = compose_quaternions_wxyz(q_frame[..., None, :], triad_axis_rotations_wxyz())
    location = np.broadcast_to(T[..., None, :3, 3], (*q.shape[:-1], 3))
    scale = np.full((*q.shape[:-1], 3), float(size))
    return InstancePoses(np.array(location), q, scale)


# --- visibility ------------------------------------------------------------------------------------------------


def visibility_runs(frames: ArrayLike, visible: ArrayLike) -> tuple[FloatArray, BoolArray]:
    """Key frames and values for one instance: keep only frames where ``visible (F,)`` changes (first always kept)."""
    f = np.asarray(frames, dtype=np.float64)
    v = np.asarray(visible, dtype=bool)
    if f.ndim != 1 or v.shape != f.shape:
        raise GeometryError(f"frames {f.shape} and visible {v.shape} must be 1-D of the same length")
    keep = np.ones(len(v), dtype=bool)
    keep[1:] = v[1:] != v[:-1]
    return f[keep], v[keep]


def exact_frame_visibility(shown_frames: ArrayLike) -> tuple[FloatArray, BoolArray]:
    """Keys that show an instance exactly on ``shown_frames`` (integers) and hide it on every other frame.

    Each shown run ``[a, b]`` gets a show key at ``a`` and a hide key at ``b + 1``; a hide key at ``a - 1`` stops the
    first show from extrapolating backwards.
    """
    shown = np.unique(np.asarray(shown_frames, dtype=np.int64))
    if len(shown) == 0:
        return np.zeros(0), np.zeros(0, dtype=bool)
    starts = shown[np.r_[True, np.diff(shown) > 1]]
    stops = shown[np.r_[np.diff(shown) > 1, True]] + 1
    frames = np.concatenate([[starts[0] - 1], np.ravel(np.column_stack([starts, stops]))])
    values = np.concatenate([[False], np.tile([True, False], len(starts))])
    return frames.astype(np.float64), values.astype(bool)


def trail_reveal(frames: ArrayLike, num_points: int) -> tuple[FloatArray, FloatArray]:
    """Bevel end factors that reveal a polyline of ``num_points`` up to point ``k`` at ``frames[k]``.

    With Blender's per-point ("RESOLUTION") bevel mapping on a poly spline, factor ``k / (num_points - 1)`` ends
    the tube exactly at point ``k``.
    """
    f = np.asarray(frames, dtype=np.float64)
    if f.ndim != 1 or len(f) != num_points:
        raise GeometryError(f"a trail of {num_points} points needs one frame per point, got frames of shape {f.shape}")
    if num_points < 2:
        raise GeometryError(f"a trail needs at least 2 points, got {num_points}")
    if np.any(np.diff(f) <= 0):
        raise GeometryError("trail frames must be strictly increasing")
    return f, np.arange(num_points, dtype=np.float64) / (num_points - 1)


def redundant_key_mask(values: ArrayLike) -> BoolArray:
    """Which of ``values (F, ...)`` (one row per key, in frame order) are needed under LINEAR interpolation.

    An interior key equal to both neighbours lies inside a constant run and can be dropped exactly; the first and
    last keys are always kept. Returns ``keep (F,)``.
    """
    v = np.asarray(values, dtype=np.float64)
    rows = v.reshape(len(v), -1)
    keep = np.ones(len(rows), dtype=bool)
    if len(rows) > 2:
        same_prev = np.all(rows[1:-1] == rows[:-2], axis=1)
        same_next = np.all(rows[1:-1] == rows[2:], axis=1)
        keep[1:-1] = ~(same_prev & same_next)
    return keep
