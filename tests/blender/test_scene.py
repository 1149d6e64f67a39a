"""Scene helpers on real bpy: camera framing over a frame range, lights, ground plane, world, saving."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

from apollo_blender_core.blender import scene as scene_helpers  # noqa: E402
from apollo_blender_core.blender.primitives import BlenderCubeSet, BlenderTextSet  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _corners(obj: object) -> list[Vector]:
    return [obj.matrix_world @ Vector(c) for c in obj.bound_box]  # type: ignore[attr-defined]


def _moving_cubes() -> BlenderCubeSet:
    cubes = BlenderCubeSet(2)
    for frame in range(1, 21):
        cubes.set_cube_at_frame([0.1 * frame, 0, 0.25], [0, 0, 0.1 * frame], [0.5, 0.3, 0.5], frame)
        cubes.set_cube_at_frame([0, -1, 0.1], [0, 0, 0], [0.2, 0.2, 0.2], frame, color=(1, 0, 0))
    return cubes


def test_frame_camera_keeps_everything_in_view_over_the_range() -> None:
    cubes = _moving_cubes()
    scene = bpy.context.scene
    camera = scene_helpers.frame_camera(cubes, frame_range=(1, 20), resolution=(320, 200), margin=0.05)
    assert scene.camera == camera
    extremes = np.array([np.inf, np.inf, -np.inf, -np.inf])
    for frame in range(1, 21):
        scene.frame_set(frame)
        for row in cubes.objects:
            for corner in _corners(row[0]):
                u, v, depth = world_to_camera_view(scene, camera, corner)
                assert depth > 0
                assert -1e-6 <= u <= 1 + 1e-6 and -1e-6 <= v <= 1 + 1e-6, (frame, u, v)
                extremes = np.minimum(extremes, [u, v, np.inf, np.inf])
                extremes[2:] = np.maximum(extremes[2:], [u, v])
    # the framing is tight: one axis spans the picture up to the margin on both sides
    spans = [(extremes[0], extremes[2]), (extremes[1], extremes[3])]
    assert any(lo < 0.06 and hi > 0.94 for lo, hi in spans), extremes


def test_frame_camera_orthographic_and_reuse() -> None:
    cubes = _moving_cubes()
    scene = bpy.context.scene
    scene.frame_set(1)
    first = scene_helpers.frame_camera(cubes.collection, orthographic=True, resolution=(200, 200))
    assert first.data.type == "ORTHO" and first.data.ortho_scale > 0.5
    again = scene_helpers.frame_camera([cubes.objects[0][0].name], azimuth_deg=90, elevation_deg=10)
    assert again == first and len(bpy.data.cameras) == 1
    for corner in _corners(cubes.objects[0][0]):
        u, v, _ = world_to_camera_view(scene, again, corner)
        assert 0 <= u <= 1 and 0 <= v <= 1


def test_frame_camera_errors_name_the_problem() -> None:
    with pytest.raises(RenderError, match="nothing to frame"):
        scene_helpers.frame_camera()
    with pytest.raises(RenderError, match="no object named 'missing'"):
        scene_helpers.frame_camera(["missing"])


def test_text_faces_the_framing_camera() -> None:
    texts = BlenderTextSet()
    label = texts.set_text_at_frame("hello", [0, 0, 1], 1)
    cubes = _moving_cubes()
    camera = scene_helpers.frame_camera(cubes, frame_range=(1, 20))
    assert label.constraints["apollo_face_camera"].target == camera
    bpy.context.scene.frame_set(1)
    text_normal = np.array(label.matrix_world)[:3, 2]
    np.testing.assert_allclose(text_normal / np.linalg.norm(text_normal), np.array(camera.matrix_world)[:3, 2],
                               atol=1e-5)


def test_lighting_presets_ground_and_world() -> None:
    _moving_cubes()
    bpy.context.scene.frame_set(1)
    lights = scene_helpers.add_lighting("studio")
    assert [light.data.type for light in lights] == ["AREA"] * 3
    assert all(light.data.energy > 0 for light in lights)
    lights = scene_helpers.add_lighting("sun")
    assert len([o for o in bpy.context.scene.objects if o.type == "LIGHT"]) == 1 == len(lights)
    assert scene_helpers.add_lighting("flat") == []
    with pytest.raises(RenderError, match="unknown lighting preset"):
        scene_helpers.add_lighting("disco")
    plane = scene_helpers.add_ground_plane(size=5.0)
    assert plane.is_shadow_catcher and plane.location.z == 0.0
    assert max(v.co.x for v in plane.data.vertices) == pytest.approx(2.5)
    lowest = scene_helpers.add_ground_plane(z=None, shadow_catcher=False)
    assert bpy.data.objects.get("apollo_ground") == lowest and not lowest.is_shadow_catcher
    assert lowest.location.z == pytest.approx(0.0, abs=1e-6)  # the cubes rest on z = 0
    world = scene_helpers.set_world_color((0.1, 0.2, 0.3), strength=0.5)
    np.testing.assert_allclose(tuple(world.color), (0.1, 0.2, 0.3), atol=1e-6)
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    assert background.inputs["Strength"].default_value == pytest.approx(0.5)


def test_save_blend_round_trip(tmp_path: Path) -> None:
    cubes = _moving_cubes()
    name = cubes.objects[0][0].name
    path = scene_helpers.save_blend(tmp_path / "figures" / "scene")
    assert path.name == "scene.blend" and path.stat().st_size > 0
    bpy.ops.wm.open_mainfile(filepath=str(path))
    reloaded = bpy.data.objects[name]
    assert reloaded["apollo_primitive"] == cubes.name
    bpy.context.scene.frame_set(20)
    np.testing.assert_allclose(tuple(reloaded.matrix_world.translation), [2.0, 0, 0.25], atol=1e-5)


def test_clear_scene_removes_factory_objects() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=False)
    assert len(bpy.context.scene.objects) > 0
    scene_helpers.clear_scene()
    assert len(bpy.context.scene.objects) == 0 and len(bpy.data.meshes) == 0
