"""Live cameras from real serialised CameraInfo and Image messages: a newer calibration and picture are shown on
the camera object, camera data, image plane, mesh and image the view already shows (no data-block created), to
the same lens, shift, pose, corners and pixels as a view built afresh from those messages, also when the picture
changes size; a saved ``.blend`` reopens with the newest picture."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.textures import assert_saved_with_its_pixels, image_of
from test_live_engine import world_points

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from apollo_blender_core.live.mirror import Mirror, RobotBuilder  # noqa: E402

INFO, IMAGE = "/camera/camera_info", "/camera/image_raw"
TYPES = {INFO: "sensor_msgs/msg/CameraInfo", IMAGE: "sensor_msgs/msg/Image"}


def messages(variant: int, size: tuple[int, int] = (64, 48)) -> dict[str, bytes]:
    """The ``variant``-th synthetic CameraInfo and Image of a ``size`` (width, height) camera, in the frame ``map``
    (the calibration's focal length and the pixels change with ``variant``)."""
    from rclpy.serialization import serialize_message

    from apollo_blender_ros.testing.synthetic_displays import DisplaySizes, display_message

    out = {}
    for topic, kind in ((INFO, "camera_info"), (IMAGE, "image")):
        built = display_message(kind, variant, DisplaySizes(image=size))
        built.header.frame_id = "map"
        out[topic] = bytes(serialize_message(built))
    return out


def show(view: Any, mirror: Mirror, sent: dict[str, bytes]) -> tuple[list[Any], list[Any]]:
    """Feed one CameraInfo and Image, apply the frame: (the camera's objects, the image's)."""
    for topic, data in sent.items():
        mirror.feed("displays", topic, [data], now_ns=0, msgtype=TYPES[topic])
    view.apply(mirror.frame(0))
    return view.display_objects(INFO), view.display_objects(IMAGE)


def new_view(name: str) -> tuple[Any, Mirror]:
    from apollo_blender_core.blender.live import LiveView

    return LiveView(name), Mirror(RobotBuilder(log=lambda line: None), fixed_frame="map")


def built_afresh(sent: dict[str, bytes], name: str) -> tuple[list[Any], list[Any]]:
    return show(*new_view(name), sent)


def camera_settings(obj: Any) -> np.ndarray:
    """Lens, sensor, shift, resolution, pixel aspect and pose of a camera object."""
    data = obj.data
    return np.array([data.lens, data.sensor_width, data.shift_x, data.shift_y, *obj["apollo_resolution"],
                     *obj["apollo_pixel_aspect"], *obj.location, *obj.rotation_quaternion, data.clip_start,
                     data.clip_end], np.float64)


def corners(points: np.ndarray) -> np.ndarray:
    """The lowest and highest world coordinates of a plane's vertices."""
    return np.stack([points.min(axis=0), points.max(axis=0)])


def blocks() -> tuple[int, ...]:
    data = bpy.data
    return tuple(len(c) for c in (data.objects, data.meshes, data.images, data.materials, data.cameras,
                                  data.collections, data.actions))


def assert_looks_alike(shown: tuple[list[Any], list[Any]], fresh: tuple[list[Any], list[Any]]) -> None:
    (camera,), (plane,) = shown
    (fresh_camera,), (fresh_plane,) = fresh
    np.testing.assert_allclose(camera_settings(camera), camera_settings(fresh_camera), atol=1e-6)
    np.testing.assert_allclose(world_points(plane), world_points(fresh_plane), atol=1e-6)
    image, fresh_image = image_of(plane), image_of(fresh_plane)
    assert tuple(image.size) == tuple(fresh_image.size)
    assert np.array_equal(np.array(image.pixels[:]), np.array(fresh_image.pixels[:]))


@pytest.mark.parametrize("sizes", [[(64, 48)] * 4, [(64, 48), (32, 20), (80, 60)]], ids=["same size", "resized"])
def test_a_newer_calibration_and_picture_are_shown_on_the_same_objects_and_data(sizes: list[tuple[int, int]]
                                                                               ) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    view, mirror = new_view("updated")
    before = show(view, mirror, messages(0, sizes[0]))
    (camera,), (plane,) = before
    data, image = (camera.data, plane.data), image_of(plane)
    first_settings, first_points = camera_settings(camera), world_points(plane)
    counts = blocks()
    for variant, size in enumerate(sizes[1:], start=1):
        assert show(view, mirror, messages(variant, size)) == before
        assert (camera.data, plane.data) == data and image_of(plane) == image and blocks() == counts
        assert tuple(image.size) == size
        assert_looks_alike(before, built_afresh(messages(variant, size), name=f"fresh {variant}"))
        counts = blocks()  # with the fresh view's
    assert not np.allclose(camera_settings(camera), first_settings)  # the lens changed with the calibration
    if sizes[-1] != sizes[0]:
        # so did the frustum's plane (its corners: the quads inside follow the picture's cells)
        assert not np.allclose(corners(world_points(plane)), corners(first_points))


def test_a_rewritten_picture_is_saved_with_its_new_pixels(tmp_path: Any) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    view, mirror = new_view("saved")
    show(view, mirror, messages(0))
    _, (plane,) = show(view, mirror, messages(5, (24, 16)))
    assert_saved_with_its_pixels(plane, tmp_path / "live.blend", (24, 16))
