"""The maths behind the Blender primitives (pure numpy): unit meshes and per-instance poses.

Every primitive kind has one unit mesh, shared by all objects of that kind; an instance is placed by an object
location, a rotation quaternion and a per-axis scale. This module computes those three arrays in bulk, so the
Blender layer only writes them into F-curves.

Conventions: metres; quaternions are returned in Blender's order ``(w, x, y, z)`` (``_wxyz`` suffix), unlike the
ROS ``(x, y, z, w)`` order used elsewhere; rpy is URDF's fixed-axis roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch)
Rx(roll)``.

Unit meshes:
    cube      edge 1, centred on the origin (scale = edge lengths).
    cylinder  radius 1, height 1 along +z, centred (scale = (r, r, height)); also the shaft of lines.
    sphere    radius 1, centred (scale = radii).
    cone      base radius 1 at z = 0, tip at z = 1 (scale = (r, r, height)); arrow heads.
    arrow     one piece along +z, length 1 (shaft radius 0.035, head radius 0.08, head length 0.22); triad axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import ReplayError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ARROW_SHAFT_RADIUS = 0.035
ARROW_HEAD_RADIUS = 0.08
ARROW_HEAD_LENGTH = 0.22

# A segment shorter than this has no direction: it keeps the identity rotation.
_MIN_LENGTH_M = 1e-12


@dataclass(frozen=True)
class UnitPrimitive:
    """One unit mesh: ``vertices (n, 3)`` metres, ``faces (m, 3)`` int64, ``smooth (m,)`` per-face smooth shading.

    Faces that must stay flat (cylinder caps, cube sides) have their own vertices, so smooth shading of the rest
    never bends their normals.
    """

    kind: str
    vertices: FloatArray
    faces: NDArray[np.int64]
    smooth: BoolArray

    def to_mesh_data(self) -> object:
        """The same geometry as an :class:`apollo_blender_core.model.meshes.MeshData` (normals computed by Blender)."""
        from apollo_blender_core.model.meshes import MeshData

        return MeshData(vertices=self.vertices, faces=self.faces, normals=None, colors=None, rgba=None)


def _as_points(value: ArrayLike, name: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ReplayError(f"{name} must have shape (..., 3) (metres), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ReplayError(f"{name} contains NaN or infinite values; give finite coordinates in metres")
    return array


def _ring(sections: int) -> FloatArray:
    angles = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _check_sections(sections: int) -> None:
    if sections < 3:
        raise ReplayError(f"a round primitive needs at least 3 sections, got {sections}")


def _disc(
    center_z: float, radius: float, sections: int, facing_up: bool, offset: int
) -> tuple[FloatArray, NDArray[np.int64]]:
    """A flat fan: centre vertex then the ring; faces wound so their normal points +z when ``facing_up``."""
    ring = _ring(sections) * radius
    vertices = np.zeros((sections + 1, 3))
    vertices[0, 2] = center_z
    vertices[1:, :2] = ring
    vertices[1:, 2] = center_z
    i = np.arange(sections)
    a = 1 + i
    b = 1 + (i + 1) % sections
    faces = np.stack([np.zeros(sections, dtype=np.int64), a, b], axis=1) if facing_up else np.stack(
        [np.zeros(sections, dtype=np.int64), b, a], axis=1
    )
    return vertices, faces.astype(np.int64) + offset


def _side(
    z0: float, r0: float, z1: float, r1: float, sections: int, offset: int
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Outward-facing band between a ring of radius r0 at z0 and one of radius r1 at z1."""
    ring = _ring(sections)
    bottom = np.column_stack([ring * r0, np.full(sections, z0)])
    top = np.column_stack([ring * r1, np.full(sections, z1)])
    vertices = np.vstack([bottom, top])
    i = np.arange(sections)
    j = (i + 1) % sections
    faces = np.vstack([np.stack([i, j, sections + j], axis=1), np.stack([i, sections + j, sections + i], axis=1)])
    return vertices, faces.astype(np.int64) + offset


def _assemble(kind: str, parts: list[tuple[FloatArray, NDArray[np.int64], bool]]) -> UnitPrimitive:
    vertices = np.vstack([p[0] for p in parts])
    faces = np.vstack([p[1] for p in parts])
    smooth = np.concatenate([np.full(len(p[1]), p[2]) for p in parts])
    return UnitPrimitive(kind, vertices.astype(np.float64), faces.astype(np.int64), smooth.astype(bool))


def unit_cube() -> UnitPrimitive:
    """Cube of edge 1 centred on the origin; 24 vertices (4 per side) so every side shades flat."""
    parts: list[tuple[FloatArray, NDArray[np.int64], bool]] = []
    offset = 0
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            corners = np.zeros((4, 3))
            corners[:, axis] = 0.5 * sign
            corners[:, u] = [-0.5, 0.5, 0.5, -0.5]
            corners[:, v] = [-0.5, -0.5, 0.5, 0.5]
            # (u, v, axis) is right-handed, so counter-clockwise in (u, v) faces +axis.
            quad = np.array([[0, 1, 2], [0, 2, 3]]) if sign > 0 else np.array([[0, 2, 1], [0, 3, 2]])
            parts.append((corners, quad.astype(np.int64) + offset, False))
            offset += 4
    return _assemble("cube", parts)


def unit_cylinder(sections: int = 32) -> UnitPrimitive:
    """Cylinder of radius 1 and height 1 along +z, centred; smooth sides, flat caps."""
    _check_sections(sections)
    side_v, side_f = _side(-0.5, 1.0, 0.5, 1.0, sections, 0)
    top_v, top_f = _disc(0.5, 1.0, sections, True, len(side_v))
    bottom_v, bottom_f = _disc(-0.5, 1.0, sections, False, len(side_v) + len(top_v))
    return _assemble("cylinder", [(side_v, side_f, True), (top_v, top_f, False), (bottom_v, bottom_f, False)])


def unit_cone(sections: int = 32) -> UnitPrimitive:
    """Cone with base radius 1 at z = 0 and its tip at z = 1; smooth side, flat base."""
    _check_sections(sections)
    # The tip is a tiny capped ring instead of one shared vertex, so smooth shading keeps the side normals.
    side_v, side_f = _side(0.0, 1.0, 1.0, 1e-4, sections, 0)
    tip_v, tip_f = _disc(1.0, 1e-4, sections, True, len(side_v))
    base_v, base_f = _disc(0.0, 1.0, sections, False, len(side_v) + len(tip_v))
    return _assemble("cone", [(side_v, side_f, True), (tip_v, tip_f, False), (base_v, base_f, False)])


def unit_sphere(rings: int = 16, sections: int = 32) -> UnitPrimitive:
    """UV sphere of radius 1 centred on the origin, smooth shaded."""
    _check_sections(sections)
    if rings < 2:
        raise ReplayError(f"a sphere needs at least 2 rings, got {rings}")
    polar = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    ring = _ring(sections)
    body = np.concatenate(
        [np.column_stack([ring * np.sin(p), np.full(sections, np.cos(p))]) for p in polar], axis=0
    )
    vertices = np.vstack([[0.0, 0.0, 1.0], body, [0.0, 0.0, -1.0]])
    north, south = 0, len(vertices) - 1
    i = np.arange(sections)
    j = (i + 1) % sections
    faces = [np.stack([np.full(sections, north), 1 + i, 1 + j], axis=1)]
    for r in range(rings - 2):
        a, b = 1 + r * sections, 1 + (r + 1) * sections
        faces.append(np.stack([a + i, b + i, b + j], axis=1))
        faces.append(np.stack([a + i, b + j, a + j], axis=1))
    last = 1 + (rings - 2) * sections
    faces.append(np.stack([np.full(sections, south), last + j, last + i], axis=1))
    return _assemble("sphere", [(vertices, np.vstack(faces).astype(np.int64), True)])


def unit_arrow(sections: int = 24) -> UnitPrimitive:
    """One-piece arrow along +z from the origin, length 1: shaft, head cone and the caps between them."""
    _check_sections(sections)
    shaft_end = 1.0 - ARROW_HEAD_LENGTH
    shaft_v, shaft_f = _side(0.0, ARROW_SHAFT_RADIUS, shaft_end, ARROW_SHAFT_RADIUS, sections, 0)
    offset = len(shaft_v)
    base_v, base_f = _disc(0.0, ARROW_SHAFT_RADIUS, sections, False, offset)
    offset += len(base_v)
    head_v, head_f = _side(shaft_end, ARROW_HEAD_RADIUS, 1.0, 1e-4, sections, offset)
    offset += len(head_v)
    # The underside of the head is an annulus from the shaft out to the head rim (faces -z).
    under_v, under_f = _side(shaft_end, ARROW_SHAFT_RADIUS, shaft_end, ARROW_HEAD_RADIUS, sections, offset)
    offset += len(under_v)
    tip_v, tip_f = _disc(1.0, 1e-4, sections, True, offset)
    return _assemble(
        "arrow",
        [
            (shaft_v, shaft_f, True),
            (base_v, base_f, False),
            (head_v, head_f, True),
            (under_v, under_f, False),
            (tip_v, tip_f, False),
        ],
    )


UNIT_PRIMITIVES = {
    "cube": unit_cube,
    "cylinder": unit_cylinder,
    "cone": unit_cone,
    "sphere": unit_sphere,
    "arrow": unit_arrow,
}


def unit_primitive(kind: str) -> UnitPrimitive:
    """The unit mesh of one primitive kind (see the module docstring for each shape)."""
    try:
        return UNIT_PRIMITIVES[kind]()
    except KeyError:
        raise ReplayError(f"unknown primitive kind {kind!r}; choose one of {sorted(UNIT_PRIMITIVES)}") from None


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


def rotation_matrix_from_quaternion_wxyz(q_wxyz: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` (w, x, y, z) -> rotation matrices ``(..., 3, 3)``."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def quaternion_wxyz_from_matrix(R: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` -> unit quaternions ``(..., 4)`` (w, x, y, z), w >= 0."""
    m = np.asarray(R, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ReplayError(f"rotation matrices must have shape (..., 3, 3), got {m.shape}")
    flat = m.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    trace = np.trace(flat, axis1=1, axis2=2)
    # Pick, per matrix, the largest of the four candidates: that branch divides by a well-conditioned number.
    diag = np.stack([trace, flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]], axis=1)
    branch = np.argmax(diag, axis=1)
    for k in range(4):
        sel = branch == k
        if not np.any(sel):
            continue
        M = flat[sel]
        if k == 0:
            s = np.sqrt(1.0 + trace[sel]) * 2.0
            out[sel] = np.stack(
                [0.25 * s, (M[:, 2, 1] - M[:, 1, 2]) / s, (M[:, 0, 2] - M[:, 2, 0]) / s, (M[:, 1, 0] - M[:, 0, 1]) / s],
                axis=1,
            )
        else:
            i = k - 1
            j, m_ = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(1.0 + M[:, i, i] - M[:, j, j] - M[:, m_, m_]) * 2.0
            q = np.empty((len(M), 4))
            q[:, 0] = (M[:, m_, j] - M[:, j, m_]) / s
            q[:, 1 + i] = 0.25 * s
            q[:, 1 + j] = (M[:, j, i] + M[:, i, j]) / s
            q[:, 1 + m_] = (M[:, m_, i] + M[:, i, m_]) / s
            out[sel] = q
    out[out[:, 0] < 0] *= -1.0
    return out.reshape((*m.shape[:-2], 4))


def quaternion_wxyz_from_xyzw(q_xyzw: ArrayLike) -> FloatArray:
    """ROS order ``(..., 4)`` (x, y, z, w) -> Blender order (w, x, y, z), normalised."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ReplayError(f"quaternions must have shape (..., 4) (x, y, z, w), got {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ReplayError("a quaternion has zero length; give a unit quaternion (x, y, z, w), e.g. (0, 0, 0, 1)")
    q = q / norm
    return np.concatenate([q[..., 3:4], q[..., :3]], axis=-1)


def make_quaternions_continuous(q_wxyz: ArrayLike, axis: int = 0) -> FloatArray:
    """Flip signs along ``axis`` (time) so consecutive quaternions lie in the same hemisphere.

    Blender interpolates quaternion channels component-wise; without this a q / -q jump swings the object the
    long way round between two keys that describe the same orientation.
    """
    q = np.moveaxis(np.array(q_wxyz, dtype=np.float64), axis, 0)
    for k in range(1, len(q)):
        flip = np.sum(q[k] * q[k - 1], axis=-1) < 0.0
        q[k][flip] *= -1.0
    return np.moveaxis(q, 0, axis)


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
        raise ReplayError(f"{name} of shape {array.shape} does not broadcast to {shape}") from None
    if np.any(out < 0) or not np.all(np.isfinite(out)):
        raise ReplayError(f"{name} must be finite and >= 0 (metres), got values in [{out.min()}, {out.max()}]")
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
        raise ReplayError(f"starts {s.shape} and ends {e.shape} must have the same shape")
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
        raise ReplayError(f"lwh (edge lengths) must be >= 0 metres, got minimum {size.min()}")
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
        raise ReplayError(f"starts {s.shape} and ends {e.shape} must have the same shape")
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
        raise ReplayError(f"T_world_frame must have shape (..., 4, 4), got {T.shape}")
    if size <= 0:
        raise ReplayError(f"triad size must be > 0 metres, got {size}")
    q_frame = quaternion_wxyz_from_matrix(T[..., :3, :3])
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
        raise ReplayError(f"frames {f.shape} and visible {v.shape} must be 1-D of the same length")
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
        raise ReplayError(f"a trail of {num_points} points needs one frame per point, got frames of shape {f.shape}")
    if num_points < 2:
        raise ReplayError(f"a trail needs at least 2 points, got {num_points}")
    if np.any(np.diff(f) <= 0):
        raise ReplayError("trail frames must be strictly increasing")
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
