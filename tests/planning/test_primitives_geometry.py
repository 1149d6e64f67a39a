"""The pure maths behind the Blender primitives: unit meshes, instance poses, rotations and visibility keys (the
quaternion conversions themselves are tested in tests/model/test_transforms.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from apollo_blender_core.errors import ApolloBlenderError, GeometryError
from apollo_blender_core.model import transforms
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz, quaternion_wxyz_to_matrix
from apollo_blender_core.planning.primitives import (
    UNIT_PRIMITIVES,
    arrow_poses,
    box_poses,
    exact_frame_visibility,
    quaternion_wxyz_from_rpy,
    quaternion_wxyz_z_to,
    segment_poses,
    sphere_poses,
    trail_reveal,
    triad_poses,
    unit_cone,
    unit_cube,
    unit_cylinder,
    unit_primitive,
    unit_sphere,
    visibility_runs,
)

RNG = np.random.default_rng(7)


def _place(points: np.ndarray, location: np.ndarray, q_wxyz: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """What Blender does with an object's loc/rot/scale: p_world = t + R (s * p)."""
    R = quaternion_wxyz_to_matrix(q_wxyz)
    return (np.asarray(points) * scale) @ R.T + location


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


@pytest.mark.parametrize("kind", sorted(UNIT_PRIMITIVES))
def test_unit_meshes_are_closed_and_face_outwards(kind: str) -> None:
    unit = unit_primitive(kind)
    assert unit.faces.dtype == np.int64 and unit.faces.max() < len(unit.vertices)
    assert unit.smooth.shape == (len(unit.faces),)
    mesh = trimesh.Trimesh(unit.vertices, unit.faces, process=False)
    mesh.merge_vertices()
    assert mesh.is_watertight, kind
    assert mesh.is_winding_consistent, kind
    assert mesh.volume > 0, f"{kind} faces point inwards"


def test_unit_mesh_sizes() -> None:
    np.testing.assert_allclose(unit_cube().vertices.min(0), [-0.5] * 3)
    np.testing.assert_allclose(unit_cube().vertices.max(0), [0.5] * 3)
    assert trimesh.Trimesh(unit_cube().vertices, unit_cube().faces).volume == pytest.approx(1.0)
    n = 32
    cylinder = trimesh.Trimesh(unit_cylinder(n).vertices, unit_cylinder(n).faces)
    assert cylinder.volume == pytest.approx(0.5 * n * np.sin(2 * np.pi / n), rel=1e-9)
    np.testing.assert_allclose(cylinder.bounds, [[-1, -1, -0.5], [1, 1, 0.5]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(unit_sphere().vertices, axis=1), 1.0)
    cone = unit_cone()
    assert cone.vertices[:, 2].min() == 0.0 and cone.vertices[:, 2].max() == 1.0
    # caps are flat, sides smooth
    assert not unit_cylinder().smooth.all() and unit_cylinder().smooth.any()
    assert unit_sphere().smooth.all() and not unit_cube().smooth.any()


def test_unknown_kind_names_the_choices() -> None:
    with pytest.raises(GeometryError, match=r"unknown primitive kind 'torus'.*cube"):
        unit_primitive("torus")
    with pytest.raises(GeometryError, match="at least 3 sections"):
        unit_cylinder(2)


def test_rpy_matches_urdf_convention_and_round_trips() -> None:
    rpy = RNG.uniform(-np.pi, np.pi, size=(20, 3))
    q = quaternion_wxyz_from_rpy(rpy)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0)
    for k in range(20):
        np.testing.assert_allclose(quaternion_wxyz_to_matrix(q[k]), _rpy_matrix(*rpy[k]), atol=1e-12)
    back = matrix_to_quaternion_wxyz(quaternion_wxyz_to_matrix(q))
    sign = np.sign(np.sum(back * q, axis=-1, keepdims=True))
    np.testing.assert_allclose(back, q * sign, atol=1e-12)


def test_geometry_errors_are_apollo_errors_and_value_errors() -> None:
    with pytest.raises(GeometryError, match=r"zero-length.*\(0, 0, 0, 1\)") as caught:
        transforms.quaternion_xyzw_to_wxyz([0, 0, 0, 0])
    assert isinstance(caught.value, ApolloBlenderError) and isinstance(caught.value, ValueError)
    with pytest.raises(GeometryError, match=r"R must have shape \(\.\.\., 3, 3\), got \(4, 4\)"):
        transforms.matrix_to_quaternion_wxyz(np.eye(4))


def test_z_to_direction_covers_opposite_and_zero() -> None:
    directions = np.vstack([RNG.normal(size=(50, 3)), [[0, 0, -3], [0, 0, 2], [0, 0, 0]]])
    q = quaternion_wxyz_z_to(directions)
    z_mapped = quaternion_wxyz_to_matrix(q)[..., :, 2]
    unit = directions[:-1] / np.linalg.norm(directions[:-1], axis=1, keepdims=True)
    np.testing.assert_allclose(z_mapped[:-1], unit, atol=1e-12)
    np.testing.assert_allclose(q[-1], [1, 0, 0, 0])


def test_segment_poses_put_the_cylinder_ends_on_the_points() -> None:
    starts = RNG.normal(size=(4, 5, 3))
    ends = RNG.normal(size=(4, 5, 3))
    poses = segment_poses(starts, ends, radius=0.02)
    assert poses.location.shape == (4, 5, 3) and poses.rotation_wxyz.shape == (4, 5, 4)
    for f in range(4):
        for i in range(5):
            placed = _place([[0, 0, -0.5], [0, 0, 0.5], [1, 0, 0.5]], poses.location[f, i],
                            poses.rotation_wxyz[f, i], poses.scale[f, i])
            np.testing.assert_allclose(placed[0], starts[f, i], atol=1e-12)
            np.testing.assert_allclose(placed[1], ends[f, i], atol=1e-12)
            assert np.linalg.norm(placed[2] - placed[1]) == pytest.approx(0.02)


def test_segment_errors_name_the_argument() -> None:
    with pytest.raises(GeometryError, match=r"starts must have shape \(\.\.\., 3\)"):
        segment_poses([1, 2], [1, 2])
    with pytest.raises(GeometryError, match="same shape"):
        segment_poses(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(GeometryError, match="radius must be finite and >= 0"):
        segment_poses(np.zeros(3), np.ones(3), radius=-1)
    with pytest.raises(GeometryError, match="NaN"):
        segment_poses([np.nan, 0, 0], np.ones(3))


def test_box_poses_place_corners() -> None:
    center, rpy, lwh = np.array([1.0, 2, 3]), np.array([0.3, -0.2, 1.1]), np.array([0.4, 0.2, 0.1])
    poses = box_poses(center, rpy, lwh)
    corner = _place([[0.5, 0.5, 0.5]], poses.location, poses.rotation_wxyz, poses.scale)[0]
    np.testing.assert_allclose(corner, center + _rpy_matrix(*rpy) @ (0.5 * lwh), atol=1e-12)
    with pytest.raises(GeometryError, match="lwh"):
        box_poses(center, rpy, [-1, 1, 1])


def test_sphere_poses_radius_forms() -> None:
    assert sphere_poses(np.zeros((2, 3)), 0.1).scale.tolist() == [[0.1] * 3] * 2
    np.testing.assert_allclose(sphere_poses(np.zeros((2, 3)), [0.1, 0.2]).scale[:, 0], [0.1, 0.2])
    np.testing.assert_allclose(sphere_poses(np.zeros(3), [0.1, 0.2, 0.3]).scale, [0.1, 0.2, 0.3])


def test_arrow_splits_into_shaft_and_head() -> None:
    start, end = np.array([0.0, 0, 0]), np.array([1.0, 1, 0])
    arrow = arrow_poses(start, end, shaft_diameter=0.02, head_diameter=0.06, head_length=0.3)
    shaft_ends = _place([[0, 0, -0.5], [0, 0, 0.5]], arrow.shaft.location, arrow.shaft.rotation_wxyz,
                        arrow.shaft.scale)
    head_tip = _place([[0, 0, 1.0]], arrow.head.location, arrow.head.rotation_wxyz, arrow.head.scale)[0]
    np.testing.assert_allclose(shaft_ends[0], start, atol=1e-12)
    np.testing.assert_allclose(head_tip, end, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(shaft_ends[1] - start), np.sqrt(2) - 0.3)
    np.testing.assert_allclose(arrow.head.scale, [0.03, 0.03, 0.3])
    short = arrow_poses(start, [0.1, 0, 0], head_length=0.5)
    np.testing.assert_allclose(short.head.scale[2], 0.1)
    np.testing.assert_allclose(short.shaft.scale[2], 0.0, atol=1e-15)


def test_triad_axes_follow_the_frame() -> None:
    T = np.eye(4)
    T[:3, :3] = _rpy_matrix(0.4, 0.1, -0.7)
    T[:3, 3] = [1, 2, 3]
    poses = triad_poses(np.stack([T, np.eye(4)]), size=0.2)
    assert poses.location.shape == (2, 3, 3)
    for axis in range(3):
        tip = _place([[0, 0, 1]], poses.location[0, axis], poses.rotation_wxyz[0, axis], poses.scale[0, axis])[0]
        np.testing.assert_allclose(tip, T[:3, 3] + 0.2 * T[:3, axis], atol=1e-12)
    with pytest.raises(GeometryError, match="size must be > 0"):
        triad_poses(T, size=0)


def _evaluate_constant(key_frames: np.ndarray, key_values: np.ndarray, frame: float) -> bool:
    index = np.searchsorted(key_frames, frame, side="right") - 1
    return bool(key_values[max(index, 0)])


def test_exact_frame_visibility_shows_only_those_frames() -> None:
    shown = [3, 4, 5, 9, 12, 13]
    frames, values = exact_frame_visibility([13, 3, 9, 4, 12, 5, 5])
    assert np.all(np.diff(frames) > 0)
    for frame in range(-2, 20):
        assert _evaluate_constant(frames, values, frame) == (frame in shown), frame
    assert exact_frame_visibility([])[0].size == 0


def test_visibility_runs_keep_only_changes() -> None:
    frames, values = visibility_runs([1, 2, 3, 4, 5, 6], [True, True, False, False, True, True])
    assert frames.tolist() == [1, 3, 5] and values.tolist() == [True, False, True]
    with pytest.raises(GeometryError, match="same length"):
        visibility_runs([1, 2], [True])


def test_trail_reveal() -> None:
    _, factors = trail_reveal([1, 2, 4, 8, 9], 5)
    assert factors.tolist() == [0, 0.25, 0.5, 0.75, 1.0]
    with pytest.raises(GeometryError, match="strictly increasing"):
        trail_reveal([1, 1, 2], 3)
    with pytest.raises(GeometryError, match="one frame per point"):
        trail_reveal([1, 2], 3)


def test_redundant_key_mask_drops_only_constant_interiors() -> None:
    from apollo_blender_core.planning.primitives import redundant_key_mask

    values = np.array([[0, 1], [0, 1], [0, 1], [1, 1], [2, 1], [2, 1]], dtype=float)
    assert redundant_key_mask(values).tolist() == [True, False, True, True, True, True]
    assert redundant_key_mask(np.zeros((1, 4))).tolist() == [True]
