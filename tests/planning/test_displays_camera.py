"""Camera displays: 100 random points project to the same pixel through the planned Blender camera (Blender's
viewplane maths, written out here) as through the pinhole ``x = K [R|t] X`` (and through ``P`` when rectified),
the camera's pose per frame, image pairing, pixels and planes in the frustum, replacement of images."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_messages import camera_info, cdr
from support.display_scenes import S, T_world, frames, moving_lookup

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays
from apollo_blender_core.planning.displays.camera import (
    CAMERA_INFO_TYPE,
    CameraModel,
    camera_model,
    image_rgba,
    pair_cameras,
    resolve_projection,
)
from apollo_blender_core.session.decode.camera import CameraInfo, Image
from apollo_blender_core.session.decode.display_decoders import decode_display

RNG = np.random.default_rng(21)
IMAGE_TYPE = "sensor_msgs/msg/Image"


def info(K: Any, P: Any = None, *, width: int = 640, height: int = 480, frame: str = "sensor", stamp_ns: int = 0,
         binning: tuple[int, int] = (0, 0), roi: tuple[int, int, int, int] = (0, 0, 0, 0)) -> CameraInfo:
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    P = np.c_[K, np.zeros(3)] if P is None else np.asarray(P, dtype=np.float64).reshape(3, 4)
    return CameraInfo(frame, stamp_ns, width, height, "plumb_bob", np.zeros(5), K, np.eye(3), P, binning, roi, False)


def image(pixels: Any, encoding: str = "rgb8", *, frame: str = "sensor", stamp_ns: int = 0) -> Image:
    return Image(frame, stamp_ns, encoding, np.asarray(pixels))


def pinhole_pixels(matrix: np.ndarray, T_world_optical: np.ndarray, X: np.ndarray) -> np.ndarray:
    """x = M [R|t] X with M = K (3, 3) or P (3, 4)."""
    X_optical = (np.linalg.inv(T_world_optical) @ np.c_[X, np.ones(len(X))].T)[:3]
    projected = matrix[:, :3] @ X_optical + (matrix[:, 3:] if matrix.shape[1] == 4 else 0.0)
    return (projected[:2] / projected[2]).T


def blender_pixels(model: CameraModel, T_world_camera: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Blender's perspective camera with a horizontal sensor fit (the viewplane of
    ``BKE_camera_params_compute_viewplane``), then ROS pixel centres (Blender's frame runs from edge to edge)."""
    W, H = model.width, model.height
    ycor = model.pixel_aspect_y / model.pixel_aspect_x
    pixsize = model.sensor_width_mm / model.lens_mm / W
    xmin, xmax = (np.array([-0.5, 0.5]) * W + model.shift_x * W) * pixsize
    ymin, ymax = (np.array([-0.5, 0.5]) * ycor * H + model.shift_y * W) * pixsize
    local = (np.linalg.inv(T_world_camera) @ np.c_[X, np.ones(len(X))].T)[:3]
    x, y = local[0] / -local[2], local[1] / -local[2]
    ndc_x, ndc_y = (x - xmin) / (xmax - xmin), (y - ymin) / (ymax - ymin)
    return np.c_[ndc_x * W - 0.5, (1.0 - ndc_y) * H - 0.5]


def points_in_view(fx: float, fy: float, cx: float, cy: float, T_world_optical: np.ndarray, n: int = 100
                   ) -> np.ndarray:
    u, v, z = RNG.uniform(0, 640, n), RNG.uniform(0, 480, n), RNG.uniform(0.3, 20.0, n)
    X = np.c_[(u - cx) / fx * z, (v - cy) / fy * z, z, np.ones(n)]
    return (T_world_optical @ X.T).T[:, :3]


K_OFF = [[610.0, 0.0, 301.7], [0.0, 655.0, 262.2], [0.0, 0.0, 1.0]]
P_RECT = [[540.0, 0.0, 350.4, -27.0], [0.0, 585.0, 205.9, 4.5], [0.0, 0.0, 1.0, 0.0]]


def plan(topics: list[DisplayMessages], **options: Any) -> list[Any]:
    stamps, numbers = frames(10, 3.0)
    return plan_displays(topics, stamps, numbers, "world", moving_lookup, 0, DisplayOptions(**options))


def topic(name: str, msgtype: str, messages: list[Any], log_s: list[float]) -> DisplayMessages:
    return DisplayMessages(name, msgtype, np.array([round(t * S) for t in log_s], np.int64), messages)


@pytest.mark.parametrize("projection", ["K", "P"])
def test_random_points_project_to_the_same_pixel_as_the_pinhole(projection: str) -> None:
    stamp = round(1.2 * S)
    calibration = info(K_OFF, P_RECT, stamp_ns=stamp)
    image_topic = "/cam/image_rect" if projection == "P" else "/cam/image_raw"
    tracks = plan([topic("/cam/camera_info", CAMERA_INFO_TYPE, [calibration], [1.5]),
                   topic(image_topic, IMAGE_TYPE, [image(np.zeros((480, 640, 3), np.uint8))], [1.5])])
    camera = tracks[0].geometry
    assert camera.model.projection == projection and camera.image_topics == (image_topic,)
    matrix = np.asarray(P_RECT if projection == "P" else K_OFF)
    T_world_optical = T_world("sensor", stamp)
    X = points_in_view(matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2], T_world_optical)
    expected = pinhole_pixels(matrix, T_world_optical, X)
    got = blender_pixels(camera.model, camera.T_world_camera[-1], X)
    assert np.abs(got - expected).max() < 0.1
    assert camera.model.fx != camera.model.fy and (camera.model.width, camera.model.height) == (640, 480)
    assert np.abs(expected - [[320, 240]]).max() > 50  # the points spread over the image


def test_pixel_aspect_holds_fx_over_fy_either_way() -> None:
    wide = camera_model(info([[700.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]))
    tall = camera_model(info([[500.0, 0, 320], [0, 700.0, 240], [0, 0, 1]]))
    assert wide.pixel_aspect_y / wide.pixel_aspect_x == pytest.approx(1.4)
    assert tall.pixel_aspect_y / tall.pixel_aspect_x == pytest.approx(500 / 700)
    assert min(wide.pixel_aspect_x, wide.pixel_aspect_y) == min(tall.pixel_aspect_x, tall.pixel_aspect_y) == 1.0


def test_binning_and_roi_give_the_pinhole_of_the_smaller_image() -> None:
    full = info(K_OFF, width=1280, height=960, binning=(2, 4), roi=(100, 40, 800, 1000))
    model = camera_model(full)
    assert (model.width, model.height) == (500, 200)
    T = np.eye(4)
    X = points_in_view(610.0, 655.0, 301.7 - 100, 262.2 - 40, T)
    u_full = pinhole_pixels(np.asarray(K_OFF), T, X) - [100, 40]
    expected = (u_full + 0.5) / [2, 4] - 0.5  # a binned pixel covers 2 x 4 pixels of the region
    got = blender_pixels(model, T @ model.T_optical_camera, X)
    assert np.abs(got - expected).max() < 0.1


def test_camera_pose_is_the_latest_camera_info_at_each_frame() -> None:
    infos = [info(K_OFF, stamp_ns=round(t * S)) for t in (0.4, 1.4)]
    (track,) = plan([topic("/cam/camera_info", CAMERA_INFO_TYPE, infos, [0.5, 1.5])])
    camera = track.geometry
    pose_at = {int(f): T for f, T in zip(camera.frames, camera.T_world_camera, strict=True)}

    def pose(frame: int) -> np.ndarray:
        return pose_at[max(f for f in pose_at if f <= frame)]

    T_optical_camera = np.diag([1.0, -1.0, -1.0, 1.0])
    for frame, stamp_s in ((1, 0.4), (6, 0.4), (15, 0.4), (16, 1.4), (31, 1.4)):
        np.testing.assert_allclose(pose(frame), T_world("sensor", round(stamp_s * S)) @ T_optical_camera,
                                   atol=1e-12)
    assert len(camera.frames) == 2  # the pose only changes once


def test_images_pair_by_namespace_then_frame_id() -> None:
    def t(name: str, msgtype: str, frame: str) -> DisplayMessages:
        return topic(name, msgtype, [info(K_OFF, frame=frame) if msgtype == CAMERA_INFO_TYPE else
                                     image(np.zeros((1, 1, 3), np.uint8), frame=frame)], [0.1])

    topics = [t("/front/camera_info", CAMERA_INFO_TYPE, "front_optical"),
              t("/rear/info", CAMERA_INFO_TYPE, "rear_optical"),
              t("/front/image_raw", IMAGE_TYPE, "whatever"),
              t("/images/rear", "sensor_msgs/msg/CompressedImage", "rear_optical"),
              t("/lonely/image", IMAGE_TYPE, "nobody"),
              t("/front/image_raw/compressed", "sensor_msgs/msg/CompressedImage", "elsewhere")]
    assert pair_cameras({m.topic: m for m in topics}) == {"/front/image_raw": "/front/camera_info",
                                                          "/images/rear": "/rear/info",
                                                          "/front/image_raw/compressed": "/front/camera_info"}
    lonely = plan([topics[4]])[0]
    assert lonely.geometry is None and any("no CameraInfo" in p for p in lonely.problems)
    rectified = info(K_OFF, P_RECT)
    assert resolve_projection("auto", rectified, ["/front/image_rect/compressed"]) == "P"
    assert resolve_projection("auto", rectified, ["/front/image_raw/compressed"]) == "K"


def test_image_planes_fill_the_frustum_and_replace_each_other() -> None:
    calibration = info(K_OFF, P_RECT)
    pictures = [image(np.full((480, 640, 3), k * 40, np.uint8), stamp_ns=round(s * S))
                for k, s in enumerate((0.2, 1.0, 2.0))]
    tracks = plan([topic("/cam/camera_info", CAMERA_INFO_TYPE, [calibration], [0.1]),
                   topic("/cam/image_raw", IMAGE_TYPE, pictures, [0.25, 1.05, 2.05])], image_distance_m=2.5)
    versions = tracks[1].geometry.versions
    assert [(v.start_frame, v.end_frame) for v in versions[:2]] == [(4, 12), (12, 22)]
    assert versions[2].start_frame == 22 and [int(v.rgba[0, 0, 0]) for v in versions] == [0, 40, 80]
    for version, stamp_s in zip(versions, (0.2, 1.0, 2.0), strict=True):
        T = T_world("sensor", round(stamp_s * S))
        corners_px = pinhole_pixels(np.asarray(K_OFF), T, version.corners_world)
        np.testing.assert_allclose(corners_px, [[-0.5, 479.5], [639.5, 479.5], [639.5, -0.5], [-0.5, -0.5]],
                                   atol=1e-9)
        depth = (np.linalg.inv(T) @ np.append(version.corners_world[0], 1.0))[2]
        assert depth == pytest.approx(2.5)
    bounded = plan([topic("/cam/camera_info", CAMERA_INFO_TYPE, [calibration], [0.1]),
                    topic("/cam/image_raw", IMAGE_TYPE, [pictures[0]] * 12, [0.1 + 0.2 * k for k in range(12)])],
                   max_versions=3)[1]
    assert len(bounded.geometry.versions) == 3 and any("12 images" in p for p in bounded.problems)


def test_images_that_cannot_be_shown_are_counted_and_reported_in_one_line() -> None:
    """Images given to the planner unchecked (the read's display rule lets none of these by)."""
    calibration = info(K_OFF, width=8, height=6)
    good, bad = image(np.zeros((6, 8, 3), np.uint8)), image(np.zeros((6, 8, 2), np.uint8), "yuv422")
    track = plan([topic("/cam/camera_info", CAMERA_INFO_TYPE, [calibration], [0.1]),
                  topic("/cam/image_raw", IMAGE_TYPE, [good, bad, good, bad, good], [0.2, 0.7, 1.2, 1.7, 2.2])])[1]
    c = track.counts
    assert (c.received, c.messages, c.kept, c.skipped_invalid) == (5, 5, 3, 2)
    assert [p for p in track.problems if p.startswith("/cam/image_raw:")] == [
        f"/cam/image_raw: 2 of 5 {IMAGE_TYPE} message(s) read are skipped, not shown (first: image encoding "
        "'yuv422' cannot be shown (use rgb8, bgr8, mono8, mono16 or a single-channel depth image))"]


def test_image_pixels_become_srgb_bytes_with_the_top_row_last() -> None:
    bgr = np.zeros((2, 3, 3), np.uint8)
    bgr[0, 0] = (10, 20, 30)
    assert image_rgba(image(bgr, "bgr8"))[0, 0].tolist() == [30, 20, 10, 255]
    assert image_rgba(image(np.full((1, 2, 1), 0x1234, np.uint16), "mono16"))[0, 0].tolist() == [0x12] * 3 + [255]
    depth = image_rgba(image(np.array([[[1.0], [3.0], [np.nan]]], np.float32), "32FC1"))
    assert depth[0, :, 0].tolist() == [0, 255, 0]
    with pytest.raises(ReplayError, match="yuv422"):
        image_rgba(image(np.zeros((1, 2, 2), np.uint8), "yuv422"))
    rows = np.zeros((480, 640, 3), np.uint8)
    rows[0] = 200  # the top row
    tracks = plan([topic("/c/camera_info", CAMERA_INFO_TYPE, [info(K_OFF)], [0.1]),
                   topic("/c/image", IMAGE_TYPE, [image(rows)], [0.1])])
    texture = tracks[1].geometry.versions[0].rgba
    assert texture[-1, 0, 0] == 200 and texture[0, 0, 0] == 0  # Blender stores images bottom row first


def test_decoded_camera_info_and_bad_calibration() -> None:
    decoded = decode_display(CAMERA_INFO_TYPE, cdr(camera_info([0.1, 0, 0, 0, 0]), CAMERA_INFO_TYPE))
    model = camera_model(decoded, "P")
    assert (model.width, model.height) == (200, 50) and model.fx == 490.0 and model.fy == 491.0 / 2
    np.testing.assert_allclose(model.T_optical_camera[:3, 3], [10.5 / 490.0, 0, 0])
    with pytest.raises(ReplayError, match=r"CameraInfo K has focal lengths fx=0, fy=0"):
        camera_model(info(np.zeros((3, 3))))
    with pytest.raises(ReplayError, match="projection 'Q'"):
        plan([topic("/c/camera_info", CAMERA_INFO_TYPE, [info(K_OFF)], [0.1])], camera_projection="Q")
