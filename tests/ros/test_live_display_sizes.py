"""Live display sizes in pixels of the picture, as replay's: measured from the view's camera (a nearer camera, smaller
points in metres, the same pixels), again when the camera moves, from a camera fitted to what is shown without one;
odometry trails spaced by their arrows' length; the Blender side's scene camera read as the same camera model."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")

from apollo_blender_core.live.display_mirror import SHOWN_FROM, camera_moved
from apollo_blender_core.live.mirror import Mirror, RobotBuilder
from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.picture import PictureCamera, plan_picture_camera
from apollo_blender_core.planning.scene_camera import sizing_boxes

TYPES = {"scan": "sensor_msgs/msg/LaserScan", "odom": "nav_msgs/msg/Odometry", "path": "nav_msgs/msg/Path"}


def serialised(kind: str, variant: int) -> bytes:
    from rclpy.serialization import serialize_message

    from apollo_blender_ros.testing.synthetic_displays import display_message

    built = display_message(kind, variant)
    built.header.frame_id = "map"
    if kind == "odom":
        built.pose.pose.position.x = 0.3 * variant  # a trail along x
    return bytes(serialize_message(built))


def mirror_of(*kinds: str, odometry: int = 1) -> Mirror:
    mirror = Mirror(RobotBuilder(log=lambda line: None), fixed_frame="map")
    for kind in kinds:
        count = odometry if kind == "odom" else 1
        mirror.feed("displays", f"/{kind}", [serialised(kind, i) for i in range(count)], now_ns=0,
                    msgtype=TYPES[kind])
    return mirror


def camera_at(distance: float, target: np.ndarray) -> PictureCamera:
    """A camera that frames a sphere of ``distance`` / 3 around ``target``: further for a larger ``distance``."""
    r = distance / 3
    return plan_picture_camera(target + np.array([[-r, -r, -r], [r, r, r]]), (1920, 1080))


def test_live_sizes_are_pixels_of_the_view_camera_and_follow_it() -> None:
    mirror = mirror_of("scan", "path")
    first = mirror.frame(0)
    boxes = sizing_boxes(list(mirror.displays._planned.values()), np.array([SHOWN_FROM]))
    centre = boxes["/scan"].mean(axis=0)
    near, far = camera_at(6.0, centre), camera_at(60.0, centre)
    d = DisplayOptions()
    radii = {}
    for name, camera in (("near", near), ("far", far)):
        frame = mirror.frame(0, camera=camera)
        assert set(frame.changed_displays) == {"/scan", "/path"}  # the camera moved: every topic measured again
        scan, path = frame.displays["/scan"].geometry, frame.displays["/path"].geometry
        for geometry, pixels, topic in ((scan, d.point_size_px, "/scan"), (path, d.line_width_px, "/path")):
            mpp = float(camera.metres_per_pixel(camera.box_depth(boxes[topic])))
            assert 2 * geometry.radius_m == pytest.approx(pixels * mpp, rel=1e-9)
        radii[name] = scan.radius_m
    assert radii["far"] > 5 * radii["near"]
    # a camera that stays put measures nothing again
    assert mirror.frame(0, camera=far).changed_displays == []
    # without a view camera, the sizes are pixels of a camera fitted to what is shown, not RViz's metres
    fitted = first.displays["/scan"].geometry.radius_m
    assert fitted != pytest.approx(0.005)


def test_a_live_odometry_trail_keeps_an_arrow_length_between_arrows() -> None:
    frame = mirror_of("odom", odometry=40).frame(0)
    trail = frame.displays["/odom"].geometry
    steps = np.linalg.norm(np.diff(trail.T_world_arrow[:, :3, 3], axis=0), axis=1)
    assert trail.counts.size >= 2 and np.all(steps >= trail.length_m - 1e-9)
    assert trail.counts.size < 40


def test_small_camera_moves_keep_the_sizes() -> None:
    camera = camera_at(10.0, np.zeros(3))
    nudged = PictureCamera(type(camera.placement)(camera.placement.location + 0.001, camera.placement.rotation,
                                                  camera.placement.rotation_wxyz, camera.placement.distance,
                                                  camera.placement.ortho_scale, camera.placement.clip_start,
                                                  camera.placement.clip_end), camera.resolution)
    assert not camera_moved(camera, nudged)
    assert camera_moved(camera, camera_at(20.0, np.zeros(3)))
    assert camera_moved(None, camera) and camera_moved(camera, None) and not camera_moved(None, None)


def test_the_scene_camera_reads_as_the_camera_model(tmp_path: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")
    from apollo_blender_core.blender.live import scene_picture_camera
    from apollo_blender_core.blender.scene import apply_picture_camera

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    assert scene_picture_camera(scene) is None
    planned = plan_picture_camera(np.array([[-1.0, -2, 0], [3, 1, 1]]), (640, 360))
    apply_picture_camera(planned, scene)
    bpy.context.view_layer.update()  # the camera's world matrix, as a redraw leaves it
    read = scene_picture_camera(scene)
    assert read is not None and read.resolution == (640, 360)
    points = np.array([[0.0, 0, 0], [2, 0.5, 1]])
    np.testing.assert_allclose(read.pixels(points), planned.pixels(points), atol=1e-3)
    np.testing.assert_allclose(read.metres_per_pixel(5.0), planned.metres_per_pixel(5.0), rtol=1e-6)
