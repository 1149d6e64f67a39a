"""Pooled primitives on real bpy: poses, colours and visibility evaluate to what was set; O(N) objects."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from apollo_blender_core.blender.primitives import (  # noqa: E402
    TRIAD_COLORS,
    BlenderArrowSet,
    BlenderCubeSet,
    BlenderCylinderSet,
    BlenderLineSet,
    BlenderSphereSet,
    BlenderTextSet,
    BlenderTrail,
    BlenderTriadSet,
)
from apollo_blender_core.errors import ReplayError  # noqa: E402

RNG = np.random.default_rng(3)


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _world(obj: object, local_points: list[list[float]]) -> np.ndarray:
    M = np.array(obj.matrix_world)  # type: ignore[attr-defined]
    p = np.asarray(local_points, dtype=float)
    return p @ M[:3, :3].T + M[:3, 3]


def _shown(obj: object) -> bool:
    return not obj.hide_render and not obj.hide_viewport  # type: ignore[attr-defined]


def test_line_set_paper_calls_pose_colour_and_exact_frames() -> None:
    lines = BlenderLineSet(3)
    assert lines.set_line_at_frame([0, 0, 0], [1, 0, 0], 5, radius=0.02, color=(1, 0, 0, 1)) == 0
    assert lines.set_line_at_frame([0, 0, 0], [0, 2, 0], 5) == 1
    assert lines.set_line_at_frame([1, 1, 1], [1, 1, 3], 6) == 0
    scene = bpy.context.scene
    first, second, third = (row[0] for row in lines.objects)
    for frame in (3, 4, 7, 8):
        scene.frame_set(frame)
        assert not any(_shown(o) for o in (first, second, third)), frame
    scene.frame_set(5)
    assert _shown(first) and _shown(second) and not _shown(third)
    ends = _world(first, [[0, 0, -0.5], [0, 0, 0.5], [1, 0, 0.5]])
    np.testing.assert_allclose(ends[:2], [[0, 0, 0], [1, 0, 0]], atol=1e-5)
    assert np.linalg.norm(ends[2] - ends[1]) == pytest.approx(0.02, abs=1e-6)
    np.testing.assert_allclose(tuple(first.color), (1, 0, 0, 1), atol=1e-6)
    np.testing.assert_allclose(tuple(second.color), lines.default_color, atol=1e-6)
    np.testing.assert_allclose(_world(second, [[0, 0, 0.5]])[0], [0, 2, 0], atol=1e-5)
    scene.frame_set(6)
    assert _shown(first) and not _shown(second)
    np.testing.assert_allclose(_world(first, [[0, 0, -0.5], [0, 0, 0.5]]), [[1, 1, 1], [1, 1, 3]], atol=1e-5)
    np.testing.assert_allclose(tuple(first.color), lines.default_color, atol=1e-6)
    assert lines.visible_at(5) == [0, 1]


def test_out_of_order_frames_still_show_exactly_their_frames() -> None:
    lines = BlenderLineSet(1)
    for frame in (10, 8, 9, 20):
        lines.set_line_at_frame([0, 0, 0], [0, 0, frame], frame)
    scene = bpy.context.scene
    obj = lines.objects[0][0]
    for frame in range(5, 24):
        scene.frame_set(frame)
        assert _shown(obj) == (frame in (8, 9, 10, 20)), frame
        if frame in (8, 9, 10, 20):
            np.testing.assert_allclose(_world(obj, [[0, 0, 0.5]])[0], [0, 0, frame], atol=1e-5)


def test_a_full_pool_is_a_clear_error() -> None:
    lines = BlenderLineSet(1)
    lines.set_line_at_frame([0, 0, 0], [1, 0, 0], 1)
    with pytest.raises(ReplayError, match=r"all 1 primitives are already used at frame 1.*BlenderLineSet\(2\)"):
        lines.set_line_at_frame([0, 0, 0], [1, 0, 0], 1)
    with pytest.raises(ReplayError, match="positive integer"):
        BlenderLineSet(0)
    with pytest.raises(ReplayError, match="colour must be 3 or 4 numbers"):
        lines.set_line_at_frame([0, 0, 0], [1, 0, 0], 2, color=(1, 0))


def test_geometry_is_shared_and_objects_do_not_grow_with_frames() -> None:
    lines = BlenderLineSet(4)
    F = 200
    frames = np.arange(1, F + 1)
    starts = RNG.normal(size=(F, 4, 3))
    lines.set_lines(starts, starts + 1.0, frames)
    other = BlenderLineSet(2)
    other.set_line_at_frame([0, 0, 0], [1, 1, 1], 3)
    objects = [row[0] for row in lines.objects + other.objects]
    assert len(bpy.data.objects) == 6
    assert len({o.data.name for o in objects}) == 1
    assert len(bpy.data.meshes) == 1
    assert len(bpy.data.materials) == 1


def test_bulk_lines_follow_arrays_with_visibility_and_hidden_outside() -> None:
    F, N = 30, 3
    frames = np.arange(10, 10 + F)
    starts = RNG.normal(size=(F, N, 3))
    ends = RNG.normal(size=(F, N, 3))
    visible = RNG.random((F, N)) < 0.7
    colors = RNG.random((F, N, 4))
    lines = BlenderLineSet(5)
    lines.set_lines(starts, ends, frames, radius=0.03, colors=colors, visible=visible)
    scene = bpy.context.scene
    for k in range(F):
        scene.frame_set(int(frames[k]))
        for i in range(N):
            obj = lines.objects[i][0]
            assert _shown(obj) == visible[k, i], (k, i)
            if visible[k, i]:
                np.testing.assert_allclose(_world(obj, [[0, 0, -0.5], [0, 0, 0.5]]), [starts[k, i], ends[k, i]],
                                           atol=1e-5)
                np.testing.assert_allclose(tuple(obj.color), colors[k, i], atol=1e-6)
        assert not _shown(lines.objects[3][0])
    for frame in (9, 10 + F):
        scene.frame_set(frame)
        assert not any(_shown(row[0]) for row in lines.objects), frame


def test_bulk_rotation_interpolates_the_short_way() -> None:
    # a line turning about x in 20 degree steps: at each half frame its direction is the mean direction
    angles = np.radians(np.arange(0, 360, 20))
    directions = np.stack([np.zeros_like(angles), -np.sin(angles), np.cos(angles)], axis=1)
    starts = np.zeros((len(angles), 1, 3))
    lines = BlenderLineSet(1)
    lines.set_lines(starts, directions[:, None, :], np.arange(1, len(angles) + 1))
    scene = bpy.context.scene
    obj = lines.objects[0][0]
    for k in range(len(angles) - 1):
        scene.frame_set(k + 1, subframe=0.5)
        axis = np.array(obj.matrix_world)[:3, 2]
        expected = directions[k] + directions[k + 1]
        cos = axis @ expected / (np.linalg.norm(axis) * np.linalg.norm(expected))
        assert cos > 0.999, k


def test_cube_set_pose_colour_alpha() -> None:
    cubes = BlenderCubeSet(2)
    center, rpy, lwh = np.array([1.0, 2.0, 0.5]), np.array([0.2, -0.4, 1.0]), np.array([0.4, 0.2, 0.1])
    cubes.set_cube_at_frame(center, rpy, lwh, 4, color=(0, 0, 1), alpha=0.25)
    bpy.context.scene.frame_set(4)
    obj = cubes.objects[0][0]
    assert _shown(obj)
    cr, sr, cp, sp, cy, sy = np.cos(rpy[0]), np.sin(rpy[0]), np.cos(rpy[1]), np.sin(rpy[1]), np.cos(rpy[2]), np.sin(
        rpy[2])
    R = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ \
        np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    np.testing.assert_allclose(_world(obj, [[0.5, 0.5, 0.5]])[0], center + R @ (0.5 * lwh), atol=1e-5)
    np.testing.assert_allclose(tuple(obj.color), (0, 0, 1, 0.25), atol=1e-6)


def test_bulk_cubes_with_ros_quaternions() -> None:
    cubes = BlenderCubeSet(1)
    half = np.sqrt(0.5)
    cubes.set_cubes(np.zeros((2, 1, 3)), [1, 2], lwh=(1.0, 2.0, 3.0),
                    quaternions_xyzw=np.array([[[0, 0, 0, 1]], [[0, 0, half, half]]]))
    scene = bpy.context.scene
    obj = cubes.objects[0][0]
    scene.frame_set(2)
    np.testing.assert_allclose(_world(obj, [[0.5, 0, 0]])[0], [0, 0.5, 0], atol=1e-5)  # x turned onto y


def test_spheres_cylinders_arrows() -> None:
    spheres = BlenderSphereSet(1)
    spheres.set_sphere_at_frame([1, 0, 0], 2, radius=0.3, color=(0, 1, 0))
    cylinders = BlenderCylinderSet(1)
    cylinders.set_cylinder_at_frame([0, 1, 0], [np.pi / 2, 0, 0], 0.1, 2.0, 2)
    arrows = BlenderArrowSet(1)
    arrows.set_arrow_at_frame([0, 0, 1], [2, 0, 1], 2, shaft_diameter=0.02, head_diameter=0.06, head_length=0.4)
    bpy.context.scene.frame_set(2)
    np.testing.assert_allclose(_world(spheres.objects[0][0], [[0, 0, 1]])[0], [1, 0, 0.3], atol=1e-5)
    # roll of 90 degrees turns the cylinder axis (+z) onto -y
    np.testing.assert_allclose(_world(cylinders.objects[0][0], [[0, 0, 0.5]])[0], [0, 0, 0], atol=1e-5)
    shaft, head = arrows.objects[0]
    np.testing.assert_allclose(_world(shaft, [[0, 0, -0.5], [0, 0, 0.5]]), [[0, 0, 1], [1.6, 0, 1]], atol=1e-5)
    base, tip, rim = _world(head, [[0, 0, 0], [0, 0, 1], [1, 0, 0]])
    np.testing.assert_allclose([base, tip], [[1.6, 0, 1], [2, 0, 1]], atol=1e-5)
    assert np.linalg.norm(rim - base) == pytest.approx(0.03, abs=1e-6)
    assert shaft.data != head.data


def test_triads_are_rgb_arrows_along_the_frame_axes() -> None:
    triads = BlenderTriadSet(2)
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [1, 2, 3]
    triads.set_triad_at_frame(T, 7, size=0.5)
    bpy.context.scene.frame_set(7)
    for axis, obj in enumerate(triads.objects[0]):
        np.testing.assert_allclose(_world(obj, [[0, 0, 1]])[0], T[:3, 3] + 0.5 * T[:3, axis], atol=1e-5)
        np.testing.assert_allclose(tuple(obj.color)[:3], TRIAD_COLORS[axis][:3], atol=1e-6)
    assert not any(_shown(o) for o in triads.objects[1])
    bulk = BlenderTriadSet(1)
    Ts = np.repeat(T[None, None], 3, axis=0)
    Ts[:, 0, 0, 3] = [0, 1, 2]
    bulk.set_triads(Ts, [1, 2, 3], size=0.2)
    bpy.context.scene.frame_set(3)
    np.testing.assert_allclose(_world(bulk.objects[0][2], [[0, 0, 0]])[0], [2, 2, 3], atol=1e-5)


def test_text_labels_reuse_objects_per_string() -> None:
    texts = BlenderTextSet(face_camera=False)
    texts.set_text_at_frame("q = 1 rad", [0, 0, 1], 1, size=0.2)
    texts.set_text_at_frame("q = 1 rad", [0, 0, 2], 3)
    texts.set_text_at_frame("goal", [1, 0, 0], 3, color=(1, 0, 0))
    assert len(texts.objects) == 2
    scene = bpy.context.scene
    label = next(o for o in texts.objects if o["apollo_text"] == "q = 1 rad")
    scene.frame_set(1)
    assert _shown(label)
    np.testing.assert_allclose(tuple(label.matrix_world.translation), [0, 0, 1], atol=1e-6)
    scene.frame_set(2)
    assert not _shown(label)
    scene.frame_set(3)
    assert _shown(label)
    np.testing.assert_allclose(tuple(label.matrix_world.translation), [0, 0, 2], atol=1e-6)
    with pytest.raises(ReplayError, match="non-empty string"):
        texts.set_text_at_frame("", [0, 0, 0], 1)


def _evaluated_vertices(obj: object) -> np.ndarray:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)  # type: ignore[attr-defined]
    mesh = evaluated.to_mesh()
    co = np.array([tuple(v.co) for v in mesh.vertices]).reshape(-1, 3)
    evaluated.to_mesh_clear()
    return co


def test_trail_grows_to_point_k_at_frame_k() -> None:
    x = np.linspace(0.0, 2.0, 9)
    points = np.column_stack([x, 0.3 * np.sin(3 * x), np.zeros_like(x)])
    frames = np.arange(1, 10) * 2
    trail = BlenderTrail(points, frames, radius=0.01)
    scene = bpy.context.scene
    for k in (2, 5, 8):
        scene.frame_set(int(frames[k]))
        co = _evaluated_vertices(trail.object)
        assert co[:, 0].max() == pytest.approx(points[k, 0], abs=0.012), k
    whole = BlenderTrail(points, None, name="whole")
    assert _evaluated_vertices(whole.object)[:, 0].max() == pytest.approx(2.0, abs=0.012)
    with pytest.raises(ReplayError, match=r"points must have shape \(T, 3\)"):
        BlenderTrail(np.zeros((1, 3)))


def test_queued_calls_are_written_before_a_plain_blender_save(tmp_path) -> None:  # type: ignore[no-untyped-def]
    lines = BlenderLineSet(1)
    lines.set_line_at_frame([0, 0, 0], [0, 0, 2], 3)
    name = lines.objects[0][0].name
    path = tmp_path / "plain.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))  # not our save_blend: the save_pre handler flushes
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects[name]
    bpy.context.scene.frame_set(3)
    assert _shown(obj)
    np.testing.assert_allclose(_world(obj, [[0, 0, 0.5]])[0], [0, 0, 2], atol=1e-5)
    bpy.context.scene.frame_set(4)
    assert not _shown(obj)


def test_per_frame_calls_merge_with_bulk_keys() -> None:
    lines = BlenderLineSet(1)
    starts = np.zeros((5, 1, 3))
    ends = np.zeros((5, 1, 3))
    ends[:, 0, 0] = np.arange(1, 6)
    lines.set_lines(starts, ends, np.arange(10, 15))
    lines.set_line_at_frame([0, 0, 0], [0, 7, 0], 20)
    lines.set_line_at_frame([0, 0, 0], [0, 0, 9], 7)
    with pytest.raises(ReplayError, match="already used at frame 12"):  # the bulk call holds that frame
        lines.set_line_at_frame([0, 0, 0], [0, 0, 9], 12)
    scene = bpy.context.scene
    obj = lines.objects[0][0]
    expected = {7: [0, 0, 9], 10: [1, 0, 0], 11: [2, 0, 0], 12: [3, 0, 0], 13: [4, 0, 0], 14: [5, 0, 0],
                20: [0, 7, 0]}
    for frame in range(5, 23):
        scene.frame_set(frame)
        assert _shown(obj) == (frame in expected), frame
        if frame in expected:
            np.testing.assert_allclose(_world(obj, [[0, 0, 0.5]])[0], expected[frame], atol=1e-5)


def test_bulk_spheres_cylinders_arrows() -> None:
    F = 4
    frames = np.arange(1, F + 1)
    centers = RNG.normal(size=(F, 2, 3))
    spheres = BlenderSphereSet(2)
    spheres.set_spheres(centers, frames, radius=np.full((F, 2), 0.2), colors=(0, 1, 0, 1))
    cylinders = BlenderCylinderSet(1)
    half = np.sqrt(0.5)
    cylinders.set_cylinders(centers[:, :1], frames, scale=(0.1, 0.1, 2.0), quaternions_xyzw=(half, 0, 0, half))
    arrows = BlenderArrowSet(2)
    up = np.array([0.0, 0.0, 1.0])
    arrows.set_arrows(centers, centers + up, frames, head_length=0.25)
    scene = bpy.context.scene
    for k in range(F):
        scene.frame_set(int(frames[k]))
        for i in range(2):
            np.testing.assert_allclose(_world(spheres.objects[i][0], [[0, 0, 1]])[0], centers[k, i] + 0.2 * up,
                                       atol=1e-5)
            tip = _world(arrows.objects[i][1], [[0, 0, 1]])[0]
            np.testing.assert_allclose(tip, centers[k, i] + up, atol=1e-5)
        # a quarter turn about x takes the cylinder axis (+z) onto -y
        axis_end = _world(cylinders.objects[0][0], [[0, 0, 0.5]])[0]
        np.testing.assert_allclose(axis_end, centers[k, 0] - np.array([0.0, 1.0, 0.0]), atol=1e-5)
    with pytest.raises(ReplayError, match=r"centers must have shape \(F, N, 3\)"):
        spheres.set_spheres(np.zeros((F, 3)), frames)
    with pytest.raises(ReplayError, match="holds 2"):
        spheres.set_spheres(np.zeros((F, 3, 3)), frames)


def test_original_toolbox_keywords_and_wireframe_cubes() -> None:
    lines = BlenderLineSet(2, collection_name="MyLines", material_type="Emission", default_color=(0, 1, 0, 1),
                           linked_material_for_each_line=False)
    assert lines.collection.name == "MyLines"
    np.testing.assert_allclose(lines.default_color, (0, 1, 0, 1))
    assert len(bpy.data.materials) == 1  # still the one shared material
    cubes = BlenderCubeSet(1, wireframe=True, wireframe_thickness=0.05)
    cubes.set_cube_at_frame([0, 0, 0], [0, 0, 0], [1, 1, 1], 1)
    bpy.context.scene.frame_set(1)
    co = _evaluated_vertices(cubes.objects[0][0])
    assert len(co) > 24  # the modifier built the edge struts
    # hollow: no vertex near the centre of any face
    assert np.min(np.linalg.norm(co[:, :2], axis=1)) > 0.3
    with pytest.raises(ReplayError, match="wireframe_thickness must be > 0"):
        BlenderCubeSet(1, wireframe=True, wireframe_thickness=0)
