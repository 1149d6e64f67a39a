"""A small session with a robot, joint states, TF and one topic of every display type RViz shows, written with
SessionWriter (CDR from rosbags), for the end-to-end display tests.

TF: ``base_link`` slides along x of ``odom`` at 0.5 m/s (50 Hz ``/tf``); ``lidar`` sits 0.5 m above it and
``camera_optical`` 0.3 m above it (``/tf_static``). Every display topic has three messages, at
:data:`MESSAGE_TIMES_S` after the start, with header stamps equal to their log times.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from apollo_blender_core.session import SessionWriter
from support.display_messages import STORE, T, pose, transform

S = 1_000_000_000
T0 = 1_700_000_000 * S
SECONDS = 2.0
MESSAGE_TIMES_S = (0.21, 0.71, 1.21)
CLOUD_POINTS = (50, 60, 70)  # points of each /points message
SCAN_RAYS = 20
SCAN_INVALID = (0, 2, 5)  # NaN ranges of each /scan message
URDF = """<robot name="tiny">
  <link name="base_link"><visual><geometry><box size="0.3 0.3 0.1"/></geometry></visual></link>
  <link name="upper"><visual><origin xyz="0 0 0.25"/><geometry><box size="0.05 0.05 0.5"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""
DISPLAY_TOPICS = {
    "/points": "sensor_msgs/msg/PointCloud2",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/plan": "nav_msgs/msg/Path",
    "/goal": "geometry_msgs/msg/PoseStamped",
    "/particles": "geometry_msgs/msg/PoseArray",
    "/odom": "nav_msgs/msg/Odometry",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/camera/image_raw": "sensor_msgs/msg/Image",
    "/display_planned_path": "moveit_msgs/msg/DisplayTrajectory",
    "/footprint": "geometry_msgs/msg/PolygonStamped",
}


def cdr(msg: object, msgtype: str) -> bytes:
    return bytes(STORE.serialize_cdr(msg, msgtype))


def header(ns: int, frame: str) -> Any:
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // S, nanosec=ns % S),
                                    frame_id=frame)


def tf_message(ns: int, parent: str, child: str, xyz: tuple[float, float, float]) -> bytes:
    stamped = T["geometry_msgs/msg/TransformStamped"](header=header(ns, parent), child_frame_id=child,
                                                      transform=transform(np.array([*xyz, 0, 0, 0, 1.0])))
    return cdr(T["tf2_msgs/msg/TFMessage"](transforms=[stamped]), "tf2_msgs/msg/TFMessage")


def cloud(ns: int, n: int, y: float = 0.0) -> Any:
    """A cloud of ``n`` points on a line from (0, y, -0.2) to (1, y, 0.2) in ``lidar``."""
    xyz = np.stack([np.linspace(0, 1, n), np.full(n, y), np.linspace(-0.2, 0.2, n)], axis=1)
    fields = [T["sensor_msgs/msg/PointField"](name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
    return T["sensor_msgs/msg/PointCloud2"](header=header(ns, "lidar"), height=1, width=n, fields=fields,
                                            is_bigendian=False, point_step=12, row_step=12 * n,
                                            data=np.frombuffer(xyz.astype("<f4").tobytes(), np.uint8).copy(),
                                            is_dense=True)


def scan(ns: int, k: int) -> Any:
    ranges = np.full(SCAN_RAYS, 2.0, np.float32)
    ranges[:SCAN_INVALID[k]] = np.nan
    return T["sensor_msgs/msg/LaserScan"](
        header=header(ns, "lidar"), angle_min=-1.0, angle_max=1.0, angle_increment=2.0 / (SCAN_RAYS - 1),
        time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=10.0, ranges=ranges,
        intensities=np.zeros(0, np.float32))


def still(k: int) -> np.ndarray:
    return np.array([0.5 * k, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0])


def display_message(topic: str, ns: int, k: int) -> Any:
    """The ``k``-th message of a display topic at log time ``ns``."""
    point32 = T["geometry_msgs/msg/Point32"]
    if topic == "/points":
        return cloud(ns, CLOUD_POINTS[k], 0.1 * k)
    if topic == "/scan":
        return scan(ns, k)
    if topic == "/map":
        info = T["nav_msgs/msg/MapMetaData"](map_load_time=header(ns, "").stamp, resolution=0.1, width=10,
                                             height=8, origin=pose(np.array([-0.5, -0.4, 0, 0, 0, 0, 1.0])))
        cells = np.where(np.arange(80) % (3 + k) == 0, 100, 0).astype(np.int8)
        return T["nav_msgs/msg/OccupancyGrid"](header=header(ns, "odom"), info=info, data=cells)
    if topic == "/plan":
        poses = [T["geometry_msgs/msg/PoseStamped"](header=header(ns, "odom"), pose=pose(still(i)))
                 for i in range(3 + k)]
        return T["nav_msgs/msg/Path"](header=header(ns, "odom"), poses=poses)
    if topic == "/goal":
        return T["geometry_msgs/msg/PoseStamped"](header=header(ns, "base_link"), pose=pose(still(k)))
    if topic == "/particles":
        return T["geometry_msgs/msg/PoseArray"](header=header(ns, "odom"), poses=[pose(still(i)) for i in range(4)])
    if topic == "/odom":
        v3 = T["geometry_msgs/msg/Vector3"]
        return T["nav_msgs/msg/Odometry"](
            header=header(ns, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(still(k)), covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=v3(x=0.5, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0)),
                covariance=np.zeros(36)))
    if topic == "/camera/camera_info":
        K = np.array([40.0, 0, 3.5, 0, 40.0, 2.5, 0, 0, 1])
        P = np.array([40.0, 0, 3.5, 0, 0, 40.0, 2.5, 0, 0, 0, 1, 0])
        return T["sensor_msgs/msg/CameraInfo"](
            header=header(ns, "camera_optical"), height=6, width=8, distortion_model="plumb_bob", d=np.zeros(5),
            k=K, r=np.eye(3).ravel(), p=P, binning_x=0, binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    if topic == "/camera/image_raw":
        pixels = np.full((6, 8, 3), 60 * k, np.uint8)
        return T["sensor_msgs/msg/Image"](header=header(ns, "camera_optical"), height=6, width=8, encoding="rgb8",
                                          is_bigendian=False, step=24, data=pixels.reshape(-1).copy())
    if topic == "/display_planned_path":
        return display_trajectory(ns, k)
    if topic == "/footprint":
        corners = [point32(x=x, y=y, z=0.0) for x, y in ((-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2))]
        return T["geometry_msgs/msg/PolygonStamped"](header=header(ns, "base_link"),
                                                     polygon=T["geometry_msgs/msg/Polygon"](points=corners))
    raise KeyError(topic)


def display_trajectory(ns: int, k: int) -> Any:
    """A planned motion of the shoulder from 0 to 1 rad in 1 s, from a start state at 0."""
    duration = T["builtin_interfaces/msg/Duration"]
    points = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.array([q]), velocities=np.zeros(0), accelerations=np.zeros(0), effort=np.zeros(0),
        time_from_start=duration(sec=0, nanosec=int(q * 0.999 * S))) for q in np.linspace(0, 1, 4 + k)]
    trajectory = T["moveit_msgs/msg/RobotTrajectory"](
        joint_trajectory=T["trajectory_msgs/msg/JointTrajectory"](header=header(ns, "odom"), joint_names=["shoulder"],
                                                                   points=points),
        multi_dof_joint_trajectory=T["trajectory_msgs/msg/MultiDOFJointTrajectory"](
            header=header(ns, "odom"), joint_names=[], points=[]))
    start = T["moveit_msgs/msg/RobotState"](
        joint_state=T["sensor_msgs/msg/JointState"](header=header(0, ""), name=["shoulder"], position=np.zeros(1),
                                                    velocity=np.zeros(0), effort=np.zeros(0)),
        multi_dof_joint_state=T["sensor_msgs/msg/MultiDOFJointState"](header=header(0, ""), joint_names=[],
                                                                      transforms=[], twist=[], wrench=[]),
        attached_collision_objects=[], is_diff=False)
    return T["moveit_msgs/msg/DisplayTrajectory"](model_id="tiny", trajectory=[trajectory], trajectory_start=start)


def write_robot_session(path: Path, topics: Mapping[str, tuple[str, Callable[[int, int], Any]]],
                        times_ns: Sequence[int]) -> Path:
    """Write the robot, its joint states and TF (see the module docstring) over :data:`SECONDS`, and for each of
    ``times_ns`` (the k-th) one message ``build(ns, k)`` of every topic ``{topic: (msgtype, build)}``."""
    with SessionWriter(path) as writer:
        _write_robot_session(writer, topics, times_ns)
    return path


def _write_robot_session(writer: SessionWriter, topics: Mapping[str, tuple[str, Callable[[int, int], Any]]],
                         times_ns: Sequence[int]) -> dict[str, int]:
    rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
    writer.write(rd, cdr(T["std_msgs/msg/String"](data=URDF), "std_msgs/msg/String"), T0)
    static = writer.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", qos={"durability": "transient_local"})
    writer.write(static, tf_message(T0, "base_link", "lidar", (0.0, 0.0, 0.5)), T0)
    writer.write(static, tf_message(T0, "base_link", "camera_optical", (0.0, 0.0, 0.3)), T0)
    js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
    channels = {topic: writer.add_topic(topic, msgtype, msgdef=STORE.generate_msgdef(msgtype, ros_version=2)[0])
                for topic, (msgtype, _) in topics.items()}
    due = list(enumerate(times_ns))
    for step in range(int(SECONDS * 50) + 1):
        t = T0 + step * S // 50
        state = T["sensor_msgs/msg/JointState"](header=header(t, ""), name=["shoulder"],
                                                position=np.array([step / 100.0]), velocity=np.zeros(0),
                                                effort=np.zeros(0))
        writer.write(js, cdr(state, "sensor_msgs/msg/JointState"), t)
        writer.write(tf, tf_message(t, "odom", "base_link", (0.5 * (t - T0) / S, 0.0, 0.0)), t)
        while due and due[0][1] <= t:
            k, ns = due.pop(0)
            for topic, (msgtype, build) in topics.items():
                writer.write(channels[topic], cdr(build(ns, k), msgtype), ns)
    return channels


def write_display_session(path: Path, *, malformed: int = 0) -> Path:
    """Write the session (see the module docstring); ``malformed`` extra /points messages of garbage bytes."""
    topics = {topic: (msgtype, lambda ns, k, topic=topic: display_message(topic, ns, k))
              for topic, msgtype in DISPLAY_TOPICS.items()}
    with SessionWriter(path) as writer:
        channels = _write_robot_session(writer, topics, [T0 + round(t * S) for t in MESSAGE_TIMES_S])
        for i in range(malformed):
            writer.write(channels["/points"], b"\x00\x01\x00\x00garbage", T0 + S + i)
    return path
