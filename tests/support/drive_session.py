"""A small log without a robot: TF only (``map -> base_link`` at 10 Hz along half a circle of :data:`RADIUS` m in
4 s, ``base_link -> laser`` static) and one LaserScan topic in ``laser``, for the trail tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from apollo_blender_core.session import SessionWriter
from support.display_messages import STORE, T, cdr, header, pose, transform

S = 1_000_000_000
T0 = 1_600_000_000 * S
RADIUS = 3.0  # base_link drives half a circle of this radius about (0, 0) in map, in 4 s


def tf(ns: int, parent: str, child: str, values: np.ndarray) -> bytes:
    stamped = T["geometry_msgs/msg/TransformStamped"](header=header(ns // S, ns % S, parent), child_frame_id=child,
                                                      transform=transform(values))
    return cdr(T["tf2_msgs/msg/TFMessage"](transforms=[stamped]), "tf2_msgs/msg/TFMessage")


def write_drive(path: Path, *, moving: bool = True) -> Path:
    """Write the log (see the module docstring); ``moving=False``: base_link stays where it starts."""
    with SessionWriter(path) as writer:
        dynamic = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        static = writer.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", qos={"durability": "transient_local"})
        writer.write(static, tf(T0, "base_link", "laser", np.array([0.2, 0, 0.3, 0, 0, 0, 1.0])), T0)
        scans = writer.add_topic("/scan", "sensor_msgs/msg/LaserScan",
                                 msgdef=STORE.generate_msgdef("sensor_msgs/msg/LaserScan", ros_version=2)[0])
        for k in range(41):
            t = T0 + k * S // 10
            angle = np.pi * k / 40 if moving else 0.0
            values = np.array([RADIUS * np.cos(angle), RADIUS * np.sin(angle), 0.0, 0, 0, np.sin(angle / 2),
                               np.cos(angle / 2)])
            writer.write(dynamic, tf(t, "map", "base_link", values), t)
            scan = T["sensor_msgs/msg/LaserScan"](
                header=header(t // S, t % S, "laser"), angle_min=-1.0, angle_max=1.0, angle_increment=0.5,
                time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=10.0,
                ranges=np.full(5, 2.0, np.float32), intensities=np.zeros(0, np.float32))
            writer.write(scans, cdr(scan, "sensor_msgs/msg/LaserScan"), t + 1000)
    return path




def write_odometry_drive(path: Path) -> Path:
    """No TF: ``/odom`` (nav_msgs/Odometry of ``base_link`` in ``odom``) at 10 Hz along the same half circle, header
    stamps 0.05 s before the log times."""
    v3 = T["geometry_msgs/msg/Vector3"]
    with SessionWriter(path) as writer:
        odom = writer.add_topic("/odom", "nav_msgs/msg/Odometry",
                                msgdef=STORE.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)[0])
        for k in range(41):
            t = T0 + k * S // 10
            angle = np.pi * k / 40
            stamp = t - S // 20
            message = T["nav_msgs/msg/Odometry"](
                header=header(stamp // S, stamp % S, "odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(np.array(
                    [RADIUS * np.cos(angle), RADIUS * np.sin(angle), 0.0, 0, 0, np.sin(angle / 2), np.cos(angle / 2)])),
                    covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36)))
            writer.write(odom, cdr(message, "nav_msgs/msg/Odometry"), t)
    return path
