"""A session in which display topics are malformed the ways drivers and hand-written publishers get them wrong,
each beside good data (a cloud, a scan, a big-endian cloud, a camera whose K is unset but P is set), written with
SessionWriter, for the display rule's end-to-end tests (the CompressedImage topics, a good one and one whose bytes
do not decompress, are there when Pillow is installed).

Robot, TF and the good topics come from :mod:`support.display_session` (``/points``, ``/scan``); every malformed
topic has :data:`MESSAGES` messages, all of them malformed in the same way, and :data:`MALFORMED` says what the
warning about it must name.
"""

from __future__ import annotations

import copy
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from support.display_messages import T, compressed_image, multi_echo_laser_scan, pose
from support.display_session import T0, S, display_message, header, write_robot_session

NAN = float("nan")
MESSAGES = 5
BIG_ENDIAN_N = 40


def _good(topic: str) -> Callable[[int, int], Any]:
    return lambda ns, k: display_message(topic, ns, k % 3)


def _changed(topic: str, change: Callable[[Any], None]) -> Callable[[int, int], Any]:
    def build(ns: int, k: int) -> Any:
        message = copy.deepcopy(display_message(topic, ns, k % 3))
        change(message)
        return message
    return build


def _set(path: str, value: Any) -> Callable[[Any], None]:
    def change(message: Any) -> None:
        *parents, last = path.split(".")
        target = message
        for name in parents:
            target = target[int(name)] if name.isdigit() else getattr(target, name)
        setattr(target, last, value)
    return change


def _quaternion(x: float, y: float, z: float, w: float) -> Callable[[Any], None]:
    def change(message: Any) -> None:
        q = message.pose.orientation
        q.x, q.y, q.z, q.w = x, y, z, w
    return change


def _all_nan_cloud(ns: int, k: int) -> Any:
    message = display_message("/points", ns, 0)
    message.data = np.frombuffer(np.full(len(message.data) // 4, np.nan, "<f4").tobytes(), np.uint8).copy()
    return message


def big_endian_xyz(n: int = BIG_ENDIAN_N) -> np.ndarray:
    """The points of the big-endian cloud, in ``lidar``: a line 1 m above the good cloud's."""
    return np.stack([np.linspace(0, 1, n), np.full(n, -0.3), np.full(n, 1.0)], axis=1)


def _big_endian_cloud(ns: int, k: int) -> Any:
    message = display_message("/points", ns, 0)
    xyz = big_endian_xyz()
    fields = [T["sensor_msgs/msg/PointField"](name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
    fields.append(T["sensor_msgs/msg/PointField"](name="intensity", offset=12, datatype=4, count=1))  # UINT16
    dtype = np.dtype({"names": ["x", "y", "z", "i"], "formats": [">f4", ">f4", ">f4", ">u2"],
                      "offsets": [0, 4, 8, 12], "itemsize": 16})
    rows = np.zeros(len(xyz), dtype)
    rows["x"], rows["y"], rows["z"] = xyz.T
    rows["i"] = np.arange(len(xyz)) * 1000
    message.fields, message.width, message.point_step, message.row_step = fields, len(xyz), 16, 16 * len(xyz)
    message.is_bigendian = True
    message.data = np.frombuffer(rows.tobytes(), np.uint8).copy()
    return message


def _info(k_zero: bool, p_zero: bool) -> Callable[[int, int], Any]:
    def build(ns: int, k: int) -> Any:
        message = display_message("/camera/camera_info", ns, 0)
        if k_zero:
            message.k = np.zeros(9)
        if p_zero:
            message.p = np.zeros(12)
        return message
    return build


def _image(ns: int, k: int) -> Any:
    return display_message("/camera/image_raw", ns, 1)


def _png(k: int) -> bytes:
    """A PNG of the camera's 8 x 6 pixels, grey ``60 * k`` (written with Pillow)."""
    import io

    from PIL import Image as PILImage

    out = io.BytesIO()
    PILImage.fromarray(np.full((6, 8, 3), 60 * (k % 3), np.uint8)).save(out, format="PNG")
    return out.getvalue()


def _compressed(corrupt: bool) -> Callable[[int, int], Any]:
    """CompressedImage builder: a PNG, or (``corrupt``) bytes that do not decompress: the first not an image at
    all, the others PNGs cut short."""
    def build(ns: int, k: int) -> Any:
        data = _png(k)
        if corrupt:
            data = b"not an image" if k == 0 else data[: len(data) // 2]
        message = compressed_image("png", data)
        message.header = header(ns, "camera_optical")
        return message
    return build


def _empty_scan(ns: int, k: int) -> Any:
    message = display_message("/scan", ns, 0)
    message.ranges = np.zeros(0, np.float32)
    return message


def _echoes(increment: float) -> Callable[[int, int], Any]:
    def build(ns: int, k: int) -> Any:
        message = multi_echo_laser_scan([[1.0, 2.0], [1.5], [2.0, 3.0]], angle_increment=increment)
        message.header = header(ns, "lidar")
        return message
    return build


def _nan_trajectory(ns: int, k: int) -> Any:
    message = display_message("/display_planned_path", ns, 0)
    message.trajectory[0].joint_trajectory.points[1].positions = np.array([NAN])
    return message


def _map_origin_nan(ns: int, k: int) -> Any:
    message = display_message("/map", ns, 0)
    message.info.origin = pose(np.array([NAN, 0, 0, 0, 0, 0, 1.0]))
    return message


MALFORMED: dict[str, tuple[str, Callable[[int, int], Any], str]] = {
    # topic: (type, builder(log ns, k), what its warning names)
    "/bad/goal_nan": ("geometry_msgs/msg/PoseStamped", _changed("/goal", _set("pose.position.x", NAN)),
                      "position (nan, 0.2, 0) is not finite"),
    "/bad/goal_zero_quaternion": ("geometry_msgs/msg/PoseStamped", _changed("/goal", _quaternion(0, 0, 0, 0)),
                                  "orientation (0, 0, 0, 0) is zero"),
    "/bad/goal_long_quaternion": ("geometry_msgs/msg/PoseStamped", _changed("/goal", _quaternion(0, 0, 0, 2)),
                                  "orientation (0, 0, 0, 2) has norm 2, far from 1"),
    "/bad/particles_nan": ("geometry_msgs/msg/PoseArray", _changed("/particles", _set("poses.2.position.y", NAN)),
                           "positions[2] (1, nan, 0) is not finite"),
    "/bad/particles_empty": ("geometry_msgs/msg/PoseArray", _changed("/particles", _set("poses", [])),
                             "empty: no poses"),
    "/bad/odom_nan": ("nav_msgs/msg/Odometry", _changed("/odom", _set("pose.pose.position.z", float("inf"))),
                      "position (0, 0.2, inf) is not finite"),
    "/bad/plan_empty": ("nav_msgs/msg/Path", _changed("/plan", _set("poses", [])), "empty: no poses"),
    "/bad/plan_nan": ("nav_msgs/msg/Path", _changed("/plan", _set("poses.1.pose.orientation.w", NAN)),
                      "orientations[1] (0, 0, 0, nan) is not finite"),
    "/bad/footprint_nan": ("geometry_msgs/msg/PolygonStamped",
                           _changed("/footprint", _set("polygon.points.0.x", NAN)), "points[0] (nan, -0.2, 0)"),
    "/bad/scan_nan_angle": ("sensor_msgs/msg/LaserScan", _changed("/scan", _set("angle_min", NAN)),
                            "angle_min nan is not finite"),
    "/bad/scan_zero_increment": ("sensor_msgs/msg/LaserScan", _changed("/scan", _set("angle_increment", 0.0)),
                                 "angle_increment 0 for 20 rays"),
    "/bad/scan_empty": ("sensor_msgs/msg/LaserScan", _empty_scan, "empty: a scan of 0 rays"),
    "/bad/echoes_zero_increment": ("sensor_msgs/msg/MultiEchoLaserScan", _echoes(0.0),
                                   "angle_increment 0 for 3 rays"),
    "/bad/map_zero_resolution": ("nav_msgs/msg/OccupancyGrid", _changed("/map", _set("info.resolution", 0.0)),
                                 "resolution 0 m is not positive"),
    "/bad/map_nan_origin": ("nav_msgs/msg/OccupancyGrid", _map_origin_nan, "origin position (nan, 0, 0) is not finite"),
    "/bad/points_all_nan": ("sensor_msgs/msg/PointCloud2", _all_nan_cloud, "no finite points among its 50"),
    "/bad/trajectory_nan": ("moveit_msgs/msg/DisplayTrajectory", _nan_trajectory,
                            "trajectory[0] points positions[1] (nan) is not finite"),
    "/uncalibrated/camera_info": ("sensor_msgs/msg/CameraInfo", _info(True, True),
                                  "K has focal lengths fx=0, fy=0 and P has focal lengths fx=0, fy=0"),
}
"""Every malformed topic: its type, its builder and what the warning about it names (the first reason)."""

GOOD: dict[str, tuple[str, Callable[[int, int], Any]]] = {
    "/points": ("sensor_msgs/msg/PointCloud2", _good("/points")),
    "/scan": ("sensor_msgs/msg/LaserScan", _good("/scan")),
    "/big_endian_points": ("sensor_msgs/msg/PointCloud2", _big_endian_cloud),
    "/echoes": ("sensor_msgs/msg/MultiEchoLaserScan", _echoes(0.2)),
    "/k_unset/camera_info": ("sensor_msgs/msg/CameraInfo", _info(True, False)),
    "/k_unset/image_raw": ("sensor_msgs/msg/Image", _image),
    "/uncalibrated/image_raw": ("sensor_msgs/msg/Image", _image),
    "/near_unit_goal": ("geometry_msgs/msg/PoseStamped", _changed("/goal", _quaternion(0, 0, 0, 0.98))),
}
"""Topics whose messages can be shown (``/uncalibrated/image_raw``'s camera cannot, so it shows nothing)."""

HAS_PILLOW = importlib.util.find_spec("PIL") is not None
if HAS_PILLOW:  # without Pillow no CompressedImage can be shown
    MALFORMED["/k_unset/image_corrupt"] = ("sensor_msgs/msg/CompressedImage", _compressed(True),
                                           "CompressedImage ('png') bytes of 12 are not an image file Pillow reads")
    GOOD["/k_unset/image_compressed"] = ("sensor_msgs/msg/CompressedImage", _compressed(False))


def message_times_ns() -> list[int]:
    """Log times of the :data:`MESSAGES` messages of each display topic."""
    return [T0 + round((0.2 + 0.35 * k) * S) for k in range(MESSAGES)]


def write_malformed_session(path: Path) -> Path:
    """Write the session (see the module docstring)."""
    topics = {**{t: (m, b) for t, (m, b, _) in MALFORMED.items()}, **GOOD}
    return write_robot_session(path, topics, message_times_ns())
