"""Camera displays on real bpy: through the Blender camera (``world_to_camera_view`` at the scene's resolution)
100 random points land on the pinhole's pixels within 0.1 px, for K and for a rectified P off-centre with
fx != fy; the camera follows the latest CameraInfo's pose; the image planes replace each other in the frustum."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402
from support.display_scenes import S, T_world, frames, moving_lookup  # noqa: E402

from apollo_blender_core.blender.displays import apply_displays, use_camera  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.camera import CameraInfo, Image  # noqa: E402

RNG = np.random.default_rng(4)
K_OFF = np.array([[610.0, 0.0, 301.7], [0.0, 655.0, 262.2], [0.0, 0.0, 1.0]])
P_RECT = np.array([[540.0, 0.0, 350.4, -27.0], [0.0, 585.0, 205.9, 4.5], [0.0, 0.0, 1.0, 0.0]])
INFO, IMAGE = "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Image"


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def camera_scene(image_topic: str, info_stamps_s: list[float], image_stamps_s: list[float]) -> tuple[Any, Any]:
    infos = [CameraInfo("sensor", round(t * S), 640, 480, "plumb_bob", np.zeros(5), K_OFF, np.eye(3), P_RECT,
                        (1, 1), (0, 0, 0, 0), False) for t in info_stamps_s]
    images = [Image("sensor", round(t * S), "mono8", np.full((480, 640, 1), 30 * k, np.uint8))
              for k, t in enumerate(image_stamps_s)]
    topics = [DisplayMessages("/cam/camera_info", INFO, np.array([round((t + 0.05) * S) for t in info_stamps_s]),
                              infos),
              DisplayMessages(image_topic, IMAGE, np.array([round((t + 0.05) * S) for t in image_stamps_s]), images)]
    stamps, numbers = frames(10, 3.0)
    tracks = plan_displays(topics, stamps, numbers, "world", moving_lookup, 0, DisplayOptions(image_distance_m=1.5))
    collections = apply_displays(tracks)
    return collections["/cam/camera_info"].objects[0], sorted(collections[image_topic].objects, key=lambda o: o.name)


def pinhole(matrix: np.ndarray, T_world_optical: np.ndarray, X: np.ndarray) -> np.ndarray:
    X_optical = (np.linalg.inv(T_world_optical) @ np.c_[X, np.ones(len(X))].T)[:3]
    projected = matrix[:, :3] @ X_optical + (matrix[:, 3:] if matrix.shape[1] == 4 else 0.0)
    return (projected[:2] / projected[2]).T


@pytest.mark.parametrize(("image_topic", "matrix"), [("/cam/image_raw", K_OFF), ("/cam/image_rect", P_RECT)])
def test_points_project_to_the_pinhole_pixels_through_the_blender_camera(image_topic: str, matrix: np.ndarray
                                                                          ) -> None:
    camera, _ = camera_scene(image_topic, [0.4, 1.4], [0.4])
    scene = bpy.context.scene
    use_camera(scene, camera)
    assert (scene.render.resolution_x, scene.render.resolution_y) == (640, 480)
    for frame, stamp_s in ((8, 0.4), (20, 1.4)):
        scene.frame_set(frame)
        T_world_optical = T_world("sensor", round(stamp_s * S))
        z = RNG.uniform(0.3, 20.0, 100)
        u, v = RNG.uniform(0, 640, 100), RNG.uniform(0, 480, 100)
        fx, fy, cx, cy = matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2]
        X = (T_world_optical @ np.c_[(u - cx) / fx * z, (v - cy) / fy * z, z, np.ones(100)].T).T[:, :3]
        expected = pinhole(matrix, T_world_optical, X)
        ndc = np.array([tuple(world_to_camera_view(scene, camera, Vector(p))) for p in X])
        got = np.c_[ndc[:, 0] * 640 - 0.5, (1.0 - ndc[:, 1]) * 480 - 0.5]
        assert np.abs(got - expected).max() < 0.1, frame
        assert np.abs(expected - [[320, 240]]).max() > 50


def test_the_camera_pose_follows_the_latest_camera_info() -> None:
    camera, _ = camera_scene("/cam/image_raw", [0.4, 1.4], [0.4])
    for frame, stamp_s in ((1, 0.4), (5, 0.4), (15, 0.4), (16, 1.4), (31, 1.4)):  # 1.45 s is logged by frame 16
        bpy.context.scene.frame_set(frame)
        expected = T_world("sensor", round(stamp_s * S)) @ np.diag([1.0, -1.0, -1.0, 1.0])
        np.testing.assert_allclose(np.array(camera.matrix_world), expected, atol=1e-5)


def test_images_replace_each_other_in_the_frustum() -> None:
    camera, planes = camera_scene("/cam/image_raw", [0.0], [0.3, 1.1, 2.0])
    scene = bpy.context.scene
    use_camera(scene, camera)
    for frame, shown in ((3, None), (5, 0), (12, 0), (13, 1), (21, 1), (22, 2), (31, 2)):
        scene.frame_set(frame)
        names = [p.name for p in planes if not p.hide_render and not p.hide_viewport]
        assert names == ([] if shown is None else [planes[shown].name]), frame
    scene.frame_set(13)
    plane = planes[1]
    evaluated = plane.evaluated_get(bpy.context.evaluated_depsgraph_get())
    corners = [np.array(evaluated.matrix_world) @ np.append(v.co, 1.0) for v in evaluated.data.vertices]
    T_world_optical = T_world("sensor", round(1.1 * S))
    pixels = pinhole(K_OFF, T_world_optical, np.array(corners)[:, :3])  # the quads of the image fill its frustum
    np.testing.assert_allclose([pixels.min(axis=0), pixels.max(axis=0)], [[-0.5, -0.5], [639.5, 479.5]], atol=1e-3)
    depth = (np.linalg.inv(T_world_optical) @ corners[0])[2]
    assert depth == pytest.approx(1.5, abs=1e-5)
    image = plane.data.materials[0].node_tree.nodes["Image Texture"].image
    assert tuple(image.size) == (640, 480) and image.pixels[0] == pytest.approx(30 / 255, abs=1e-3)
