"""Pose, path, odometry, polygon and camera decoding against rosbags' deserialize_cdr of the same bytes (little
and big-endian CDR), images against pixels written byte by byte with struct, transforms against scipy."""

from __future__ import annotations

import importlib.util
import io
import struct
from typing import Any

import numpy as np
import pytest
from support.display_messages import (
    STORE,
    T,
    camera_info,
    cdr,
    compressed_image,
    header,
    image,
    odometry,
    path,
    pose,
    pose_stamped,
    random_poses,
    reference_matrices,
)

from apollo_blender_core.session.decode.camera import (
    CAMERA_INFO_TYPE,
    COMPRESSED_IMAGE_TYPE,
    IMAGE_TYPE,
    compressed_pixels,
    decode_camera_info,
    decode_compressed_image,
    decode_image,
)
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.poses import (
    ODOMETRY_TYPE,
    PATH_TYPE,
    POLYGON_STAMPED_TYPE,
    POSE_ARRAY_TYPE,
    POSE_STAMPED_TYPE,
    POSE_WITH_COVARIANCE_STAMPED_TYPE,
    decode_odometry,
    decode_path,
    decode_polygon_stamped,
    decode_pose_array,
    decode_pose_stamped,
    decode_pose_with_covariance_stamped,
)

ENDIANS = pytest.mark.parametrize("little", [True, False], ids=["CDR LE", "CDR BE"])
HAS_PILLOW = importlib.util.find_spec("PIL") is not None


def as_pose(p: Any) -> np.ndarray:
    """A rosbags Pose as 7 numbers."""
    position, q = p.position, p.orientation
    return np.array([position.x, position.y, position.z, q.x, q.y, q.z, q.w])


@ENDIANS
def test_pose_stamped_and_with_covariance(little: bool) -> None:
    values = random_poses(np.random.default_rng(0), 1)[0]
    data = cdr(pose_stamped("/map", values), POSE_STAMPED_TYPE, little_endian=little)
    got = decode_pose_stamped(data)
    msg = STORE.deserialize_cdr(data, POSE_STAMPED_TYPE)
    assert (got.frame_id, got.stamp_ns, got.covariance) == ("map", 4_000_000_017, None)
    np.testing.assert_array_equal(np.concatenate([got.position, got.orientation]), as_pose(msg.pose))
    np.testing.assert_allclose(got.T_frame_pose, reference_matrices(values), atol=1e-12)

    cov = np.arange(36.0)
    data = cdr(T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=header(1, 2, "map"), pose=T[
        "geometry_msgs/msg/PoseWithCovariance"](pose=pose(values), covariance=cov)),
        POSE_WITH_COVARIANCE_STAMPED_TYPE, little_endian=little)
    got = decode_pose_with_covariance_stamped(data)
    assert got.covariance is not None
    np.testing.assert_array_equal(got.covariance, cov.reshape(6, 6))
    np.testing.assert_array_equal(got.position, values[:3])


@ENDIANS
@pytest.mark.parametrize("n", [0, 1, 6])
def test_pose_array_and_path(little: bool, n: int) -> None:
    poses = random_poses(np.random.default_rng(n), n)
    data = cdr(T["geometry_msgs/msg/PoseArray"](header=header(3, 0, "odom"), poses=[pose(p) for p in poses]),
               POSE_ARRAY_TYPE, little_endian=little)
    got = decode_pose_array(data)
    msg = STORE.deserialize_cdr(data, POSE_ARRAY_TYPE)
    assert len(got) == n and got.T_frame_poses.shape == (n, 4, 4)
    np.testing.assert_array_equal(np.concatenate([got.positions, got.orientations], axis=1).reshape(-1, 7),
                                  np.array([as_pose(p) for p in msg.poses]).reshape(-1, 7))
    np.testing.assert_allclose(got.T_frame_poses, reference_matrices(poses), atol=1e-12)

    frames = ["", "a", "map", "odom_long_frame", "b", "cc"][:n]  # each length shifts the next pose's alignment
    data = cdr(path(poses, frames), PATH_TYPE, little_endian=little)
    got_path = decode_path(data)
    msg = STORE.deserialize_cdr(data, PATH_TYPE)
    assert got_path.frame_id == "odom" and len(got_path) == n
    np.testing.assert_array_equal(got_path.positions, np.array([as_pose(p.pose)[:3] for p in msg.poses]).reshape(-1, 3))
    np.testing.assert_array_equal(got_path.orientations,
                                  np.array([as_pose(p.pose)[3:] for p in msg.poses]).reshape(-1, 4))
    np.testing.assert_array_equal(got_path.stamps_ns,
                                  [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec for p in msg.poses])


def test_unset_orientation_is_the_identity() -> None:
    got = decode_pose_stamped(cdr(pose_stamped("map", np.array([1.0, 2, 3, 0, 0, 0, 0])), POSE_STAMPED_TYPE))
    np.testing.assert_array_equal(got.T_frame_pose, [[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]])


@ENDIANS
def test_odometry(little: bool) -> None:
    rng = np.random.default_rng(5)
    values, twist = random_poses(rng, 1)[0], rng.normal(size=6)
    pose_cov, twist_cov = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    data = cdr(odometry(values, twist, pose_cov, twist_cov), ODOMETRY_TYPE, little_endian=little)
    got = decode_odometry(data)
    msg = STORE.deserialize_cdr(data, ODOMETRY_TYPE)
    assert (got.frame_id, got.child_frame_id, got.stamp_ns) == ("odom", "base_link", 5_000_000_006)
    np.testing.assert_array_equal(np.concatenate([got.position, got.orientation]), as_pose(msg.pose.pose))
    np.testing.assert_array_equal(got.pose_covariance.ravel(), msg.pose.covariance)
    np.testing.assert_array_equal(got.twist_covariance.ravel(), msg.twist.covariance)
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    np.testing.assert_array_equal(np.concatenate([got.linear_velocity, got.angular_velocity]),
                                  [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])
    np.testing.assert_allclose(got.T_frame_child, reference_matrices(values), atol=1e-12)


@ENDIANS
def test_polygon_stamped(little: bool) -> None:
    corners = np.random.default_rng(2).normal(size=(5, 3)).astype(np.float32)
    msg = T["geometry_msgs/msg/PolygonStamped"](header=header(1, 1, "map"), polygon=T["geometry_msgs/msg/Polygon"](
        points=[T["geometry_msgs/msg/Point32"](x=float(x), y=float(y), z=float(z)) for x, y, z in corners]))
    got = decode_polygon_stamped(cdr(msg, POLYGON_STAMPED_TYPE, little_endian=little))
    assert got.points.dtype == np.float64
    np.testing.assert_array_equal(got.points, corners)


@ENDIANS
def test_camera_info(little: bool) -> None:
    data = cdr(camera_info([0.1, -0.25, 0.001, 0.002, 0.05, 0.3, 0.2, 0.1]), CAMERA_INFO_TYPE, little_endian=little)
    got = decode_camera_info(data)
    msg = STORE.deserialize_cdr(data, CAMERA_INFO_TYPE)
    assert (got.width, got.height, got.distortion_model, got.frame_id) == (640, 480, "plumb_bob", "camera_optical")
    np.testing.assert_array_equal(got.D, msg.d)
    np.testing.assert_array_equal(got.K, np.asarray(msg.k).reshape(3, 3))
    np.testing.assert_array_equal(got.R, np.asarray(msg.r).reshape(3, 3))
    np.testing.assert_array_equal(got.P, np.asarray(msg.p).reshape(3, 4))
    assert got.P[0, 3] == -10.5 and got.K[1, 2] == 240.25
    assert (got.binning, got.roi, got.do_rectify) == ((1, 2), (3, 4, 100, 200), True)


IMAGES = {  # encoding: (numpy kind, channels, struct format)
    "rgb8": ("u1", 3, "B"), "bgr8": ("u1", 3, "B"), "rgba8": ("u1", 4, "B"), "mono8": ("u1", 1, "B"),
    "mono16": ("u2", 1, "H"), "16UC3": ("u2", 3, "H"), "32FC1": ("f4", 1, "f"), "64FC1": ("f8", 1, "d"),
    "8SC2": ("i1", 2, "b"), "32SC1": ("i4", 1, "i"), "bayer_rggb8": ("u1", 1, "B"), "yuv422": ("u1", 2, "B"),
}


@pytest.mark.parametrize("big", [False, True], ids=["pixels LE", "pixels BE"])
@pytest.mark.parametrize("padding", [0, 3])
@pytest.mark.parametrize("encoding", list(IMAGES))
def test_image_pixels_skip_row_padding(encoding: str, padding: int, big: bool) -> None:
    kind, channels, fmt = IMAGES[encoding]
    height, width = 3, 5
    rng = np.random.default_rng(len(encoding) + padding)
    if kind[0] == "f":
        expected = rng.normal(size=(height, width, channels)).astype(kind)
    else:
        info = np.iinfo(np.dtype(kind))
        expected = rng.integers(info.min, info.max, size=(height, width, channels), endpoint=True).astype(kind)
    size = np.dtype(kind).itemsize
    step = width * channels * size + padding
    buf = bytearray(b"\xee" * (height * step))
    for (r, c, k), value in np.ndenumerate(expected):
        struct.pack_into((">" if big else "<") + fmt, buf, r * step + (c * channels + k) * size, value.item())
    got = decode_image(cdr(image(encoding, height, width, step, bytes(buf), big_endian=big), IMAGE_TYPE))
    assert (got.encoding, got.height, got.width, got.frame_id) == (encoding, height, width, "camera")
    assert got.pixels.dtype == np.dtype(kind) and got.pixels.dtype.isnative and got.pixels.flags.c_contiguous
    np.testing.assert_array_equal(got.pixels, expected)


@pytest.mark.parametrize(("encoding", "height", "width", "step", "size", "problem"), [
    ("rgb8", 2, 4, 11, 22, "step 11 is shorter than a row of 4 rgb8 pixels (12 bytes)"),
    ("mono16", 2, 4, 8, 15, "15 data bytes for 2 rows of step 8 (expected 16)"),
    ("rgb8", 2, 4, 12, 25, "25 data bytes for 2 rows of step 12 (expected 24)"),
    ("hsv8", 1, 1, 3, 3, "unknown image encoding 'hsv8'"),
    ("16FC1", 1, 1, 2, 2, "unknown image encoding '16FC1'"),
])
def test_image_malformed(encoding: str, height: int, width: int, step: int, size: int, problem: str) -> None:
    data = cdr(image(encoding, height, width, step, bytes(size)), IMAGE_TYPE)
    with pytest.raises(MalformedMessageError, match="malformed sensor_msgs/msg/Image: ") as caught:
        decode_image(data)
    assert problem in str(caught.value)


@ENDIANS
def test_compressed_image_keeps_its_bytes(little: bool) -> None:
    payload = np.random.default_rng(1).bytes(333)
    data = cdr(compressed_image("bgr8; jpeg compressed bgr8", payload), COMPRESSED_IMAGE_TYPE, little_endian=little)
    got = decode_compressed_image(data)
    assert (got.format, got.data, got.frame_id) == ("bgr8; jpeg compressed bgr8", payload, "camera")
    assert got.data == bytes(STORE.deserialize_cdr(data, COMPRESSED_IMAGE_TYPE).data)


@pytest.mark.skipif(not HAS_PILLOW, reason="Pillow is not installed")
def test_compressed_pixels_png_jpeg_and_compressed_depth() -> None:
    from PIL import Image as PILImage

    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 256, (6, 9, 3), dtype=np.uint8)
    depth = rng.integers(0, 65536, (5, 7), dtype=np.uint16)

    def encoded(pixels: np.ndarray, fmt: str) -> bytes:
        out = io.BytesIO()
        PILImage.fromarray(pixels).save(out, format=fmt)
        return out.getvalue()

    png = decode_compressed_image(cdr(compressed_image("rgb8; png compressed rgb8", encoded(rgb, "PNG")),
                                      COMPRESSED_IMAGE_TYPE))
    np.testing.assert_array_equal(compressed_pixels(png), rgb)
    depth_header = struct.pack("<iff", 0, 1.0, 0.0)
    packed = compressed_image("16UC1; compressedDepth png", depth_header + encoded(depth, "PNG"))
    got = compressed_pixels(decode_compressed_image(cdr(packed, COMPRESSED_IMAGE_TYPE)))
    assert got.shape == (5, 7, 1)
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got[:, :, 0], depth)
    flat = np.full((8, 8, 3), (200, 30, 90), np.uint8)
    jpeg = compressed_pixels(decode_compressed_image(cdr(compressed_image("jpeg", encoded(flat, "JPEG")),
                                                         COMPRESSED_IMAGE_TYPE)))
    assert jpeg.shape == (8, 8, 3) and np.abs(jpeg.astype(int) - flat).max() <= 3  # RGB order, lossy
    with pytest.raises(MalformedMessageError, match="'jpeg'\\) bytes of 10 are not an image file Pillow reads"):
        compressed_pixels(decode_compressed_image(cdr(compressed_image("jpeg", b"not a jpeg"),
                                                      COMPRESSED_IMAGE_TYPE)))


@pytest.mark.skipif(HAS_PILLOW, reason="Pillow is installed")
def test_compressed_pixels_without_pillow_says_what_to_install() -> None:
    got = decode_compressed_image(cdr(compressed_image("png", b"\x89PNG"), COMPRESSED_IMAGE_TYPE))
    with pytest.raises(MalformedMessageError, match=r"needs Pillow \(pip install pillow\)"):
        compressed_pixels(got)
