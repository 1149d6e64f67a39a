"""Builders of display messages (point clouds, poses, images, trajectories) with rosbags, for the display decoder
tests and benchmarks: a Humble store with MoveIt's types added, and the pieces most messages share."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from apollo_blender_core.session.decode.moveit_types import moveit_types
from apollo_blender_core.session.decode.typestores import build_typestore, default_store

STORE = build_typestore(default_store(), {}, extra=moveit_types())
T = STORE.types


def cdr(msg: object, msgtype: str, *, little_endian: bool = True) -> bytes:
    return bytes(STORE.serialize_cdr(msg, msgtype, little_endian=little_endian))


def header(sec: int, nanosec: int, frame: str) -> Any:
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame)


def duration(ns: int) -> Any:
    return T["builtin_interfaces/msg/Duration"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def pose(values: np.ndarray) -> Any:
    """A ``geometry_msgs/Pose`` from 7 numbers (x, y, z, qx, qy, qz, qw)."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in values)
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))


def transform(values: np.ndarray) -> Any:
    """A ``geometry_msgs/Transform`` from 7 numbers (x, y, z, qx, qy, qz, qw)."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in values)
    return T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                                            rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 7) positions and unit xyzw quaternions."""
    q = rng.normal(size=(n, 4))
    return np.concatenate([rng.uniform(-5, 5, (n, 3)), q / np.linalg.norm(q, axis=1, keepdims=True)], axis=1)


def reference_matrices(poses: np.ndarray) -> np.ndarray:
    """(..., 7) -> (..., 4, 4) with scipy's rotations (an implementation independent of the decoders')."""
    flat = poses.reshape(-1, 7)
    out = np.tile(np.eye(4), (flat.shape[0], 1, 1))
    if flat.shape[0]:
        out[:, :3, :3] = Rotation.from_quat(flat[:, 3:]).as_matrix()
    out[:, :3, 3] = flat[:, :3]
    return out.reshape(*poses.shape[:-1], 4, 4)


def point_cloud2(height: int, width: int, fields: list[tuple[str, int, int, int]], point_step: int,
                 row_step: int, data: bytes, *, big_endian: bool = False, frame: str = "lidar") -> Any:
    return T["sensor_msgs/msg/PointCloud2"](
        header=header(7, 123, frame), height=height, width=width,
        fields=[T["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=big_endian, point_step=point_step, row_step=row_step,
        data=np.frombuffer(data, np.uint8).copy(), is_dense=False)


def laser_scan(ranges: list[float], intensities: list[float], *, range_min: float = 0.2, range_max: float = 8.0
               ) -> Any:
    return T["sensor_msgs/msg/LaserScan"](
        header=header(3, 5, "/laser"), angle_min=-1.5, angle_max=1.5, angle_increment=3.0 / max(len(ranges) - 1, 1),
        time_increment=1e-4, scan_time=0.1, range_min=range_min, range_max=range_max,
        ranges=np.array(ranges, np.float32), intensities=np.array(intensities, np.float32))


def multi_echo_laser_scan(ranges: list[list[float]], intensities: list[list[float]] | None = None, *,
                          angle_min: float = -0.4, angle_increment: float = 0.2) -> Any:
    """A MultiEchoLaserScan in ``/horizontal_laser_link``: per ray its echoes (ranges 0.1..8 m valid)."""
    echo = T["sensor_msgs/msg/LaserEcho"]
    return T["sensor_msgs/msg/MultiEchoLaserScan"](
        header=header(7, 11, "/horizontal_laser_link"), angle_min=angle_min,
        angle_max=angle_min + angle_increment * (len(ranges) - 1), angle_increment=angle_increment,
        time_increment=1e-4, scan_time=0.05, range_min=0.1, range_max=8.0,
        ranges=[echo(echoes=np.array(r, np.float32)) for r in ranges],
        intensities=[echo(echoes=np.array(i, np.float32)) for i in (intensities or [])])


def occupancy_grid(width: int, height: int, cells: np.ndarray, origin: np.ndarray) -> Any:
    info = T["nav_msgs/msg/MapMetaData"](map_load_time=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                                         resolution=0.05, width=width, height=height, origin=pose(origin))
    return T["nav_msgs/msg/OccupancyGrid"](header=header(9, 0, "map"), info=info, data=cells.astype(np.int8))


def pose_stamped(frame: str, values: np.ndarray, sec: int = 4) -> Any:
    return T["geometry_msgs/msg/PoseStamped"](header=header(sec, 17, frame), pose=pose(values))


def path(poses: np.ndarray, frames: list[str]) -> Any:
    return T["nav_msgs/msg/Path"](header=header(2, 0, "/odom"), poses=[
        pose_stamped(frame, values, sec=i) for i, (values, frame) in enumerate(zip(poses, frames, strict=True))])


def odometry(values: np.ndarray, twist: np.ndarray, pose_cov: np.ndarray, twist_cov: np.ndarray) -> Any:
    v3 = T["geometry_msgs/msg/Vector3"]
    return T["nav_msgs/msg/Odometry"](
        header=header(5, 6, "odom"), child_frame_id="/base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(values), covariance=pose_cov.ravel()),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v3(x=twist[0], y=twist[1], z=twist[2]),
                                               angular=v3(x=twist[3], y=twist[4], z=twist[5])),
            covariance=twist_cov.ravel()))


def camera_info(D: list[float]) -> Any:
    K = np.array([500.0, 0.0, 320.5, 0.0, 501.0, 240.25, 0.0, 0.0, 1.0])
    P = np.array([490.0, 0.0, 321.0, -10.5, 0.0, 491.0, 241.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(1, 2, "camera_optical"), height=480, width=640, distortion_model="plumb_bob",
        d=np.array(D), k=K, r=np.eye(3).ravel(), p=P, binning_x=1, binning_y=2,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=3, y_offset=4, height=100, width=200, do_rectify=True))


def image(encoding: str, height: int, width: int, step: int, data: bytes, *, big_endian: bool = False) -> Any:
    return T["sensor_msgs/msg/Image"](header=header(8, 9, "camera"), height=height, width=width, encoding=encoding,
                                      is_bigendian=big_endian, step=step, data=np.frombuffer(data, np.uint8).copy())


def compressed_image(fmt: str, data: bytes) -> Any:
    return T["sensor_msgs/msg/CompressedImage"](header=header(8, 9, "camera"), format=fmt,
                                                data=np.frombuffer(data, np.uint8).copy())


def joint_trajectory(names: list[str], times_ns: list[int], positions: list[list[float]],
                     velocities: list[list[float]]) -> Any:
    point = T["trajectory_msgs/msg/JointTrajectoryPoint"]
    return T["trajectory_msgs/msg/JointTrajectory"](header=header(0, 0, "world"), joint_names=names, points=[
        point(positions=np.array(p, np.float64), velocities=np.array(v, np.float64),
              accelerations=np.array([0.5] * len(p)), effort=np.zeros(0), time_from_start=duration(t))
        for t, p, v in zip(times_ns, positions, velocities, strict=True)])


def multi_dof_trajectory(names: list[str], times_ns: list[int], poses: np.ndarray) -> Any:
    """``poses`` (T, m, 7)."""
    twist = T["geometry_msgs/msg/Twist"]
    v3 = T["geometry_msgs/msg/Vector3"]
    point = T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"]
    return T["trajectory_msgs/msg/MultiDOFJointTrajectory"](header=header(0, 0, "odom"), joint_names=names, points=[
        point(transforms=[transform(p) for p in row], velocities=[twist(linear=v3(x=1.0, y=0.0, z=0.0),
                                                                        angular=v3(x=0.0, y=0.0, z=0.5))] * len(row),
              accelerations=[], time_from_start=duration(t))
        for t, row in zip(times_ns, poses, strict=True)])


def attached_box(link: str) -> Any:
    """An AttachedCollisionObject holding a box, a mesh and a plane (bytes the RobotState decoder must skip)."""
    point = T["geometry_msgs/msg/Point"]
    obj = T["moveit_msgs/msg/CollisionObject"](
        header=header(0, 0, link), pose=pose(np.array([0, 0, 0.1, 0, 0, 0, 1.0])), id="tool",
        type=T["object_recognition_msgs/msg/ObjectType"](key="k", db="d"),
        primitives=[T["shape_msgs/msg/SolidPrimitive"](type=1, dimensions=np.array([0.1, 0.2, 0.3]),
                                                       polygon=T["geometry_msgs/msg/Polygon"](points=[]))],
        primitive_poses=[pose(np.array([0, 0, 0, 0, 0, 0, 1.0]))],
        meshes=[T["shape_msgs/msg/Mesh"](
            triangles=[T["shape_msgs/msg/MeshTriangle"](vertex_indices=np.array([0, 1, 2], np.uint32))],
            vertices=[point(x=0.0, y=0.0, z=0.0), point(x=1.0, y=0.0, z=0.0), point(x=0.0, y=1.0, z=0.0)])],
        mesh_poses=[pose(np.array([1, 0, 0, 0, 0, 0, 1.0]))],
        planes=[T["shape_msgs/msg/Plane"](coef=np.array([0, 0, 1, 0.5]))], plane_poses=[pose(np.zeros(7))],
        subframe_names=["tip"], subframe_poses=[pose(np.array([0, 0, 0.2, 0, 0, 0, 1.0]))], operation=0)
    return T["moveit_msgs/msg/AttachedCollisionObject"](
        link_name=link, object=obj, touch_links=["hand", "finger"],
        detach_posture=joint_trajectory(["finger"], [0], [[0.04]], [[]]), weight=0.3)


def robot_state(names: list[str], positions: list[float], dof_names: list[str], dof_poses: np.ndarray) -> Any:
    return T["moveit_msgs/msg/RobotState"](
        joint_state=T["sensor_msgs/msg/JointState"](header=header(0, 0, ""), name=names,
                                                    position=np.array(positions, np.float64),
                                                    velocity=np.zeros(0), effort=np.zeros(0)),
        multi_dof_joint_state=T["sensor_msgs/msg/MultiDOFJointState"](
            header=header(0, 0, "odom"), joint_names=dof_names, transforms=[transform(p) for p in dof_poses],
            twist=[], wrench=[]),
        attached_collision_objects=[attached_box("hand")], is_diff=False)


ARM = ["shoulder", "elbow", "wrist"]


def display_trajectory(rng: np.random.Generator) -> Any:
    """Two RobotTrajectories (an arm only; the arm and a planar base) from a start state with a base pose."""
    times = [0, 250_000_000, 1_500_000_000, 2_000_000_001]
    arm = rng.uniform(-2, 2, (4, 3)).tolist()
    first = T["moveit_msgs/msg/RobotTrajectory"](
        joint_trajectory=joint_trajectory(ARM, times, arm, [[]] * 4),
        multi_dof_joint_trajectory=multi_dof_trajectory([], [], np.zeros((0, 0, 7))))
    second = T["moveit_msgs/msg/RobotTrajectory"](
        joint_trajectory=joint_trajectory(ARM, times[:3], arm[:3], arm[:3]),
        multi_dof_joint_trajectory=multi_dof_trajectory(["virtual_joint"], times[:3],
                                                        random_poses(rng, 3).reshape(3, 1, 7)))
    start = robot_state(ARM, arm[0], ["virtual_joint"], random_poses(rng, 1))
    return T["moveit_msgs/msg/DisplayTrajectory"](model_id="panda", trajectory=[first, second],
                                                  trajectory_start=start)


def sample_messages() -> dict[str, bytes]:
    """One small, valid CDR message of every display type."""
    rng = np.random.default_rng(0)
    xyz = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("rgb", 16, 7, 1), ("intensity", 20, 2, 1)]
    color = T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0)
    messages = {
        "sensor_msgs/msg/PointCloud2": point_cloud2(2, 3, xyz, 24, 72, rng.bytes(144)),
        "sensor_msgs/msg/LaserScan": laser_scan([1.0, 2.0, np.nan, 4.0], [1.0, 2.0, 3.0, 4.0]),
        "sensor_msgs/msg/MultiEchoLaserScan": multi_echo_laser_scan([[1.0, 2.5], [], [np.nan, 3.0]],
                                                                    [[5.0, 6.0], [], [7.0, 8.0]]),
        "nav_msgs/msg/OccupancyGrid": occupancy_grid(3, 2, np.array([-1, 0, 100, 50, 0, -1]),
                                                     np.array([1, 2, 0, 0, 0, 0, 1.0])),
        "geometry_msgs/msg/PoseStamped": pose_stamped("map", random_poses(rng, 1)[0]),
        "geometry_msgs/msg/PoseWithCovarianceStamped": T["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header=header(1, 1, "map"), pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose(random_poses(rng, 1)[0]), covariance=rng.normal(size=36))),
        "geometry_msgs/msg/PoseArray": T["geometry_msgs/msg/PoseArray"](
            header=header(1, 1, "map"), poses=[pose(p) for p in random_poses(rng, 3)]),
        "nav_msgs/msg/Path": path(random_poses(rng, 3), ["a", "bb", "ccc"]),
        "nav_msgs/msg/Odometry": odometry(random_poses(rng, 1)[0], rng.normal(size=6), rng.normal(size=(6, 6)),
                                          rng.normal(size=(6, 6))),
        "geometry_msgs/msg/PolygonStamped": T["geometry_msgs/msg/PolygonStamped"](
            header=header(1, 1, "map"), polygon=T["geometry_msgs/msg/Polygon"](points=[
                T["geometry_msgs/msg/Point32"](x=1.0, y=2.0, z=3.0),
                T["geometry_msgs/msg/Point32"](x=4.0, y=5.0, z=6.0)])),
        "sensor_msgs/msg/CameraInfo": camera_info([0.1, -0.2, 0.0, 0.001, 0.0]),
        "sensor_msgs/msg/Image": image("rgb8", 2, 3, 12, rng.bytes(24)),
        "sensor_msgs/msg/CompressedImage": compressed_image("jpeg", rng.bytes(40)),
        "trajectory_msgs/msg/JointTrajectory": joint_trajectory(ARM, [0, 10], [[1, 2, 3], [4, 5, 6]], [[], []]),
        "trajectory_msgs/msg/MultiDOFJointTrajectory": multi_dof_trajectory(
            ["base"], [0, 5], random_poses(rng, 2).reshape(2, 1, 7)),
        "moveit_msgs/msg/DisplayTrajectory": display_trajectory(rng),
        "moveit_msgs/msg/DisplayRobotState": T["moveit_msgs/msg/DisplayRobotState"](
            state=robot_state(ARM, [0.1, 0.2, 0.3], [], np.zeros((0, 7))),
            highlight_links=[T["moveit_msgs/msg/ObjectColor"](id="hand", color=color)], hide=False),
    }
    return {msgtype: cdr(msg, msgtype) for msgtype, msg in messages.items()}
