"""Display messages for the synthetic load (:mod:`.synthetic_traffic`): maps, scans, paths, poses, odometry,
camera info, images, point clouds and planned trajectories whose every field is a function of the message's index,
so a test can build again exactly what was sent. Building a message needs the ROS message packages, not rclpy.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint")


#: The display streams ``--display KIND=HZ`` adds, by kind: (topic, heavy). ``map`` is latched: published once,
#: transient-local, before any subscriber exists (its rate is ignored).
DISPLAY_STREAMS = {
    "map": ("/map", False), "scan": ("/scan", False), "path": ("/plan", False), "odom": ("/odom", False),
    "pose": ("/goal_pose", False), "poses": ("/particle_cloud", False), "polygon": ("/footprint", False),
    "camera_info": ("/camera/camera_info", False), "trajectory": ("/joint_trajectory", False),
    "image": ("/camera/image_raw", True), "compressed_image": ("/camera/image_raw/compressed", True),
    "cloud": ("/camera/depth/points", True),
}


@dataclass(frozen=True)
class DisplaySizes:
    """How big the display messages are: rays per scan, points per cloud, image and map (width, height)."""

    scan_rays: int = 360
    cloud_points: int = 1000
    image: tuple[int, int] = (64, 48)
    map: tuple[int, int] = (40, 30)


def _stamp(header: Any, i: int, frame: str) -> None:
    header.stamp.sec, header.stamp.nanosec = 1000 + i, (i * 1_000_003) % 1_000_000_000
    header.frame_id = frame


def _set_pose(pose: Any, x: float, y: float, yaw: float) -> None:
    pose.position.x, pose.position.y, pose.position.z = x, y, 0.1
    pose.orientation.z, pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)


def image_pixels(i: int, width: int, height: int) -> Any:
    """The i-th test image: (height, width, 3) uint8."""
    return ((np.arange(height * width * 3, dtype=np.int64) * 7 + i) % 256).astype(np.uint8).reshape(height, width, 3)


def png_bytes(pixels: Any) -> bytes:
    """An 8-bit RGB PNG file of ``pixels`` (height, width, 3) uint8."""
    import struct
    import zlib

    height, width, _ = pixels.shape

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    rows = b"".join(b"\0" + pixels[r].tobytes() for r in range(height))  # filter type 0 per row
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


@lru_cache(maxsize=4)
def _cloud_base(n: int) -> Any:
    t = np.arange(n, dtype=np.float32) * np.float32(0.01)
    return np.stack([np.cos(t) * 2, np.sin(t) * 2, t * np.float32(0.001), (t * 10) % 100], axis=1)


def cloud_points(i: int, n: int) -> Any:
    """The i-th test cloud: (n, 4) float32 x, y, z, intensity (the cloud of 0 shifted by 1 mm per index in x)."""
    points = _cloud_base(n).copy()
    points[:, 0] += np.float32(0.001 * i)
    return points


def display_message(kind: str, i: int, sizes: DisplaySizes = DisplaySizes()) -> Any:
    """The i-th message of display stream ``kind`` (a key of :data:`DISPLAY_STREAMS`): each field is a function of
    ``i``, so a test can build again what was sent."""
    if kind == "map":
        from nav_msgs.msg import OccupancyGrid

        grid = OccupancyGrid()
        _stamp(grid.header, i, "map")
        width, height = sizes.map
        grid.info.resolution, grid.info.width, grid.info.height = 0.05, width, height
        _set_pose(grid.info.origin, -1.0, -0.5, 0.3)
        grid.data = [(k * 7 + i) % 102 - 1 for k in range(width * height)]  # -1 (unknown) .. 100
        return grid
    if kind == "scan":
        from sensor_msgs.msg import LaserScan

        scan = LaserScan()
        _stamp(scan.header, i, "laser")
        n = sizes.scan_rays
        scan.angle_min, scan.angle_increment = -math.pi, 2 * math.pi / n
        scan.angle_max = scan.angle_min + (n - 1) * scan.angle_increment
        scan.time_increment, scan.scan_time, scan.range_min, scan.range_max = 1e-5, 0.025, 0.1, 10.0
        rays = np.arange(n)
        scan.ranges = array.array("f", (1.0 + 0.5 * np.sin(rays * 0.05 + i * 0.1)).astype(np.float32).tobytes())
        scan.intensities = array.array("f", ((rays + i) % 100).astype(np.float32).tobytes())
        return scan
    if kind in ("path", "poses"):
        from geometry_msgs.msg import PoseArray, PoseStamped
        from nav_msgs.msg import Path

        many: Any = Path() if kind == "path" else PoseArray()
        _stamp(many.header, i, "map")
        for j in range(20 if kind == "path" else 10):
            stamped = PoseStamped()
            _stamp(stamped.header, i + j, "map")
            _set_pose(stamped.pose, 0.1 * j, 0.01 * i, 0.1 * j)
            if kind == "path":
                many.poses.append(stamped)
            else:
                many.poses.append(stamped.pose)
        return many
    if kind == "odom":
        from nav_msgs.msg import Odometry

        odom = Odometry(child_frame_id="base_link")
        _stamp(odom.header, i, "odom")
        _set_pose(odom.pose.pose, 0.01 * i, -0.02 * i, 0.05 * i)
        odom.pose.covariance = [0.001 * k for k in range(36)]
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = 0.5, 0.1 + 0.001 * i
        odom.twist.covariance = [0.002 * k for k in range(36)]
        return odom
    if kind == "pose":
        from geometry_msgs.msg import PoseStamped

        goal = PoseStamped()
        _stamp(goal.header, i, "map")
        _set_pose(goal.pose, 0.1 * i, 1.0, -0.2 * i)
        return goal
    if kind == "polygon":
        from geometry_msgs.msg import Point32, PolygonStamped

        footprint = PolygonStamped()
        _stamp(footprint.header, i, "base_link")
        footprint.polygon.points = [Point32(x=sx * (0.3 + 0.001 * i), y=sy * 0.2) for sx, sy in
                                    ((1, 1), (-1, 1), (-1, -1), (1, -1))]
        return footprint
    if kind == "camera_info":
        from sensor_msgs.msg import CameraInfo

        info = CameraInfo(distortion_model="plumb_bob")
        _stamp(info.header, i, "camera")
        info.width, info.height = sizes.image
        f = 500.0 + i
        info.d = [0.1, -0.05, 0.0, 0.0, 0.001 * i]
        info.k = [f, 0.0, info.width / 2, 0.0, f, info.height / 2, 0.0, 0.0, 1.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [f, 0.0, info.width / 2, 0.0, 0.0, f, info.height / 2, 0.0, 0.0, 0.0, 1.0, 0.0]
        return info
    if kind == "trajectory":
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        plan = JointTrajectory(joint_names=list(UR5_JOINTS))
        _stamp(plan.header, i, "base_link")
        for t in range(5):
            point = JointTrajectoryPoint()
            point.positions = [math.sin(0.1 * (i + t) + j) for j in range(len(UR5_JOINTS))]
            point.velocities = [0.01 * (t + j) for j in range(len(UR5_JOINTS))]
            point.time_from_start.sec, point.time_from_start.nanosec = t, 250_000_000 * (i % 4)
            plan.points.append(point)
        return plan
    if kind in ("image", "compressed_image"):
        from sensor_msgs.msg import CompressedImage, Image

        pixels = image_pixels(i, *sizes.image)
        if kind == "compressed_image":
            compressed = CompressedImage(format="png", data=png_bytes(pixels))
            _stamp(compressed.header, i, "camera")
            return compressed
        height, width, _ = pixels.shape
        image = Image(height=height, width=width, encoding="rgb8", step=width * 3, data=pixels.tobytes())
        _stamp(image.header, i, "camera")
        return image
    if kind == "cloud":
        from sensor_msgs.msg import PointCloud2, PointField

        points = cloud_points(i, sizes.cloud_points)
        cloud = PointCloud2(height=1, width=len(points), point_step=16, row_step=16 * len(points), is_dense=True,
                            fields=[PointField(name=name, offset=4 * k, datatype=PointField.FLOAT32, count=1)
                                    for k, name in enumerate(("x", "y", "z", "intensity"))])
        _stamp(cloud.header, i, "camera")
        cloud.data = points.tobytes()
        return cloud
    raise ValueError(f"unknown display kind {kind!r}; known: {', '.join(DISPLAY_STREAMS)}")
