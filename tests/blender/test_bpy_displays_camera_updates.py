"""Camera updaters on real bpy: a newer single-pose camera track (another calibration and resolution) shown on the
camera object its applier made equals a fresh applier call, with the same object and camera data; newer images of
another size on the same frame spans equal fresh planes on every frame; a keyed camera, a camera without a pose
and images without a CameraInfo are refused (applied anew)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, frames, moving_lookup  # noqa: E402
from support.textures import assert_same_textures  # noqa: E402
from test_bpy_displays_updates import assert_same_on_every_frame, updated_and_fresh  # noqa: E402

from apollo_blender_core.blender.displays import DISPLAY_UPDATERS, apply_displays  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.camera import CameraInfo, Image  # noqa: E402

INFO, IMAGE = "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Image"


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def info(width: int, height: int, f: float, t: float) -> CameraInfo:
    K = np.array([[f, 0.0, 0.45 * width], [0.0, 1.1 * f, 0.55 * height], [0.0, 0.0, 1.0]])
    return CameraInfo("sensor", round(t * S), width, height, "plumb_bob", np.zeros(5), K, np.eye(3),
                      np.c_[K, np.zeros(3)], (1, 1), (0, 0, 0, 0), False)


def camera_tracks(width: int, height: int, f: float, info_s: list[float], image_s: list[float],
                  with_info: bool = True) -> dict[str, Any]:
    """The ``camera`` and ``camera_image`` tracks (topic ``/t``) of CameraInfos at ``info_s`` and mono images of
    ``width`` x ``height`` at ``image_s``."""
    rng = np.random.default_rng(int(f))
    images = [Image("sensor", round(t * S), "mono8", rng.integers(0, 256, (height, width, 1), np.uint8))
              for t in image_s]
    topics = [DisplayMessages("/t", IMAGE, np.array([round((t + 0.05) * S) for t in image_s]), images)]
    if with_info:
        topics.append(DisplayMessages("/camera_info", INFO, np.array([round((t + 0.05) * S) for t in info_s]),
                                      [info(width, height, f, t) for t in info_s]))
    stamps, numbers = frames(10, 4.0)
    tracks = plan_displays(topics, stamps, numbers, "world", moving_lookup, 0, DisplayOptions(image_distance_m=1.2))
    return {"camera" if track.kind == "camera" else "images": track for track in tracks}


def settings(obj: Any) -> np.ndarray:
    data = obj.data
    return np.array([data.lens, data.sensor_width, data.shift_x, data.shift_y, *obj["apollo_resolution"],
                     *obj["apollo_pixel_aspect"], *obj.location, *obj.rotation_quaternion])


def test_a_single_pose_camera_with_another_calibration_updates_in_place_and_a_keyed_one_is_refused() -> None:
    first = camera_tracks(64, 48, 500.0, [0.5], [0.5])["camera"]
    newer = camera_tracks(80, 30, 650.0, [1.5], [1.5])["camera"]
    (camera,), (fresh,) = (list(apply_displays([track])[track.topic].objects) for track in (first, newer))
    data, cameras = camera.data, len(bpy.data.cameras)
    before = settings(camera)
    assert DISPLAY_UPDATERS["camera"](first, newer, [camera])
    assert camera.data == data and len(bpy.data.cameras) == cameras
    np.testing.assert_allclose(settings(camera), settings(fresh), atol=1e-6)
    assert not np.allclose(settings(camera), before)
    keyed = camera_tracks(64, 48, 500.0, [0.5, 1.5], [0.5])["camera"]
    assert len(keyed.geometry.frames) > 1 and not DISPLAY_UPDATERS["camera"](newer, keyed, [camera])
    (keyed_camera,) = apply_displays([keyed])[keyed.topic].objects
    assert not DISPLAY_UPDATERS["camera"](keyed, newer, [keyed_camera])  # its pose keys would stay
    unposed = camera_tracks(64, 48, 500.0, [], [0.5])
    assert unposed["camera"].geometry is None and unposed["images"].geometry is None
    assert not DISPLAY_UPDATERS["camera"](first, unposed["camera"], [camera])


def test_images_of_another_size_on_the_same_spans_update_in_place() -> None:
    first = camera_tracks(6, 4, 500.0, [0.2], [0.25, 1.0])["images"]
    newer = camera_tracks(9, 5, 520.0, [0.2], [0.25, 1.0])["images"]
    objects, fresh = updated_and_fresh(first, newer)
    assert_same_on_every_frame(objects, fresh)
    assert_same_textures(objects, fresh, (9, 5))
    without_info = camera_tracks(9, 5, 520.0, [0.2], [0.25, 1.0], with_info=False)["images"]
    assert without_info.geometry is None and not DISPLAY_UPDATERS["camera_image"](newer, without_info, objects)
