"""Synthetic sessions for the world-display figures (examples 11 to 13), written with ``SessionWriter`` as CDR from
rosbags' serializer, as a recorder would store them.

- :func:`write_navigation_session`: a TurtleBot3 (from ``../shared/data`` when present, else a box on two wheels)
  drives through a two-room occupancy grid along its planned path: ``/map``, ``/plan``, ``/goal_pose``, ``/odom``,
  ``/scan`` (ray-cast in the map), ``/tf``, ``/joint_states`` and its ``/robot_description`` with the meshes.
- :func:`write_tabletop_session`: a UR5 (joint names only: replay it with the examples' URDD) at a table whose
  objects a head camera sees: ``/camera/depth/points`` (coloured), ``/camera/color/image_raw`` and its CameraInfo,
  ray-cast from the same analytic scene, and optionally a planned ``/display_planned_path``.

:func:`replay` plans and builds a session's scene (camera and lights are left to the example), and
:func:`finish_beside` renders a camera's view next to its recorded image.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from example_support import PROJECT, figure_arguments

from apollo_blender_core.session import SessionWriter
from apollo_blender_core.session.decode.moveit_types import moveit_types
from apollo_blender_core.session.decode.typestores import build_typestore, default_store

S = 1_000_000_000
T0 = 1_700_000_000 * S
STORE = build_typestore(default_store(), {}, extra=moveit_types())
T = STORE.types
LATCHED = {"durability": "transient_local"}
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint"]


# ------------------------------------------------------------------------------------------------ message pieces

def header(ns: int, frame: str) -> Any:
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // S, nanosec=ns % S),
                                    frame_id=frame)


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (its trace is kept away from -1 by the scenes here)."""
    w = np.sqrt(max(1.0 + np.trace(R), 1e-12)) / 2
    return ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose(xyz: Any, R: np.ndarray) -> Any:
    x, y, z, w = quaternion(R)
    position = T["geometry_msgs/msg/Point"](**dict(zip("xyz", map(float, xyz), strict=True)))
    return T["geometry_msgs/msg/Pose"](position=position,
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))


def tf_message(ns: int, parent: str, child: str, xyz: Any, R: np.ndarray | None = None) -> Any:
    x, y, z, w = quaternion(np.eye(3) if R is None else R)
    transform = T["geometry_msgs/msg/Transform"](
        translation=T["geometry_msgs/msg/Vector3"](**dict(zip("xyz", map(float, xyz), strict=True))),
        rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))
    return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
        header=header(ns, parent), child_frame_id=child, transform=transform)])


def joint_state(ns: int, names: list[str], positions: Any) -> Any:
    return T["sensor_msgs/msg/JointState"](header=header(ns, ""), name=names,
                                           position=np.asarray(positions, np.float64), velocity=np.zeros(0),
                                           effort=np.zeros(0))


class Recording:
    """A SessionWriter that registers each topic on its first message and serializes messages to CDR."""

    def __init__(self, writer: SessionWriter) -> None:
        self.writer = writer
        self.channels: dict[str, int] = {}

    def put(self, topic: str, msg: Any, ns: int, *, latched: bool = False) -> None:
        msgtype = type(msg).__msgtype__
        if topic not in self.channels:
            self.channels[topic] = self.writer.add_topic(
                topic, msgtype, msgdef=STORE.generate_msgdef(msgtype, ros_version=2)[0],
                qos=LATCHED if latched else None)
        self.writer.write(self.channels[topic], bytes(STORE.serialize_cdr(msg, msgtype)), ns)


# ------------------------------------------------------------------------------------------------ navigation

MAP_RESOLUTION = 0.05
WAYPOINTS = np.array([[1.0, 1.1], [2.6, 1.5], [3.9, 3.2], [4.6, 3.4], [5.6, 2.0], [7.0, 1.2]])
SPEED = 0.45  # m/s
DRIVEN = 0.72  # the share of the path driven when the session ends
WHEEL_RADIUS = 0.033
FALLBACK_URDF = """<robot name="rover">
  <link name="base_footprint"/>
  <link name="base_link"><visual><origin xyz="-0.03 0 0.07"/><geometry><box size="0.16 0.15 0.1"/></geometry>
    <material name="body"><color rgba="0.25 0.3 0.35 1"/></material></visual></link>
  <link name="base_scan"><visual><geometry><cylinder radius="0.035" length="0.03"/></geometry></visual></link>
  <link name="wheel_left_link"><visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.033" length="0.02"/>
    </geometry></visual></link>
  <link name="wheel_right_link"><visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.033" length="0.02"/>
    </geometry></visual></link>
  <joint name="base_joint" type="fixed"><parent link="base_footprint"/><child link="base_link"/>
    <origin xyz="0 0 0.01"/></joint>
  <joint name="scan_joint" type="fixed"><parent link="base_link"/><child link="base_scan"/>
    <origin xyz="-0.032 0 0.172"/></joint>
  <joint name="wheel_left_joint" type="continuous"><parent link="base_link"/><child link="wheel_left_link"/>
    <origin xyz="0 0.08 0.023"/><axis xyz="0 1 0"/></joint>
  <joint name="wheel_right_joint" type="continuous"><parent link="base_link"/><child link="wheel_right_link"/>
    <origin xyz="0 -0.08 0.023"/><axis xyz="0 1 0"/></joint>
</robot>"""


def two_rooms() -> tuple[np.ndarray, np.ndarray]:
    """An 8.4 x 5.4 m map (rows, columns) of int8 cells: two rooms joined by a door, furniture, an unknown rim;
    and each occupied cell's reflectivity (0..100) for the scan's intensities."""
    rows, cols = round(5.4 / MAP_RESOLUTION), round(8.4 / MAP_RESOLUTION)
    y, x = (np.mgrid[0:rows, 0:cols] + 0.5) * MAP_RESOLUTION
    cells = np.full((rows, cols), -1, np.int8)
    inside = (x > 0.2) & (x < 8.2) & (y > 0.2) & (y < 5.2)
    cells[inside] = 0
    walls = inside & ((x < 0.3) | (x > 8.1) | (y < 0.3) | (y > 5.1) | ((abs(x - 4.2) < 0.05) & (abs(y - 3.3) > 0.5)))
    furniture = np.zeros_like(walls)
    for x0, y0, x1, y1 in ((1.4, 3.6, 2.6, 4.4), (2.9, 0.3, 3.5, 0.8), (5.8, 3.9, 7.4, 4.6), (6.0, 2.4, 6.5, 2.9)):
        furniture |= (x > x0) & (x < x1) & (y > y0) & (y < y1)
    cells[walls | furniture] = 100
    reflectivity = np.where(furniture, 90.0, np.where(walls, 35.0, 0.0))
    return cells, reflectivity


def smooth_path(points: np.ndarray, step: float = 0.05) -> np.ndarray:
    """A polyline through the waypoints' corners, rounded (Chaikin) and resampled every ``step`` metres."""
    for _ in range(4):
        q, r = 0.75 * points[:-1] + 0.25 * points[1:], 0.25 * points[:-1] + 0.75 * points[1:]
        points = np.vstack([points[:1], np.stack([q, r], axis=1).reshape(-1, 2), points[-1:]])
    length = np.append(0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    s = np.arange(0.0, length[-1], step)
    return np.stack([np.interp(s, length, points[:, 0]), np.interp(s, length, points[:, 1])], axis=1)


def laser_ranges(cells: np.ndarray, reflectivity: np.ndarray, xy: np.ndarray, angles: np.ndarray,
                 max_range: float = 3.5) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (inf where nothing is hit) and intensities of rays from ``xy`` marched through the grid."""
    r = np.arange(0.12, max_range, MAP_RESOLUTION / 3)
    px = xy[0] + np.cos(angles)[:, None] * r
    py = xy[1] + np.sin(angles)[:, None] * r
    i = np.clip((py / MAP_RESOLUTION).astype(int), 0, cells.shape[0] - 1)
    j = np.clip((px / MAP_RESOLUTION).astype(int), 0, cells.shape[1] - 1)
    hit = cells[i, j] == 100
    first = np.argmax(hit, axis=1)
    found = hit[np.arange(len(angles)), first]
    ranges = np.where(found, r[first], np.inf).astype(np.float32)
    shine = reflectivity[i[np.arange(len(angles)), first], j[np.arange(len(angles)), first]]
    return ranges, np.where(found, shine + 10 * np.cos(3 * angles), 0).astype(np.float32)


def turtlebot_description() -> tuple[str, dict[str, bytes]]:
    """The TurtleBot3 Burger's URDF and its mesh files by ``package://`` URI, else the fallback rover (no files)."""
    folder = PROJECT.parent / "shared" / "data" / "urdf" / "turtlebot3_burger"
    urdf = folder / "turtlebot3_description" / "urdf" / "turtlebot3_burger.urdf"
    if not urdf.is_file():
        return FALLBACK_URDF, {}
    meshes = {f"package://{p.relative_to(folder).as_posix()}": p.read_bytes() for p in folder.rglob("*.stl")}
    return urdf.read_text(), meshes


@dataclass(frozen=True)
class NavigationRun:
    """What :func:`write_navigation_session` wrote: the session and the path the robot follows (map frame)."""

    session: Path
    path_xy: np.ndarray


def write_navigation_session(path: Path) -> NavigationRun:
    """Write the navigation session (see the module docstring) to ``path``."""
    cells, reflectivity = two_rooms()
    route = smooth_path(WAYPOINTS)
    heading = np.arctan2(*np.gradient(route, axis=0)[:, ::-1].T)
    duration = DRIVEN * len(route) * 0.05 / SPEED
    xml, meshes = turtlebot_description()
    with SessionWriter(path) as writer:
        rec = Recording(writer)
        rec.put("/robot_description", T["std_msgs/msg/String"](data=xml), T0, latched=True)
        for uri, data in meshes.items():
            writer.add_asset(uri, data)
        rec.put("/tf_static", tf_message(T0, "map", "odom", (0, 0, 0)), T0, latched=True)
        rec.put("/tf_static", tf_message(T0, "base_footprint", "base_link", (0, 0, 0.01)), T0, latched=True)
        rec.put("/tf_static", tf_message(T0, "base_link", "base_scan", (-0.032, 0, 0.172)), T0, latched=True)
        info = T["nav_msgs/msg/MapMetaData"](map_load_time=header(T0, "").stamp, resolution=MAP_RESOLUTION,
                                             width=cells.shape[1], height=cells.shape[0],
                                             origin=pose((0, 0, -0.02), np.eye(3)))  # under the arrows
        rec.put("/map", T["nav_msgs/msg/OccupancyGrid"](header=header(T0, "map"), info=info, data=cells.ravel()),
                T0, latched=True)
        plan = [T["geometry_msgs/msg/PoseStamped"](header=header(T0, "map"), pose=pose((x, y, 0.0), yaw_matrix(a)))
                for (x, y), a in zip(route[::2], heading[::2], strict=True)]
        rec.put("/plan", T["nav_msgs/msg/Path"](header=header(T0, "map"), poses=plan), T0 + S // 10)
        rec.put("/goal_pose", T["geometry_msgs/msg/PoseStamped"](
            header=header(T0, "map"), pose=pose((*route[-1], 0.0), yaw_matrix(heading[-1]))), T0 + S // 10)
        angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
        for step in range(int(duration * 30) + 1):
            t, ns = step / 30, T0 + step * S // 30
            s = t * SPEED / 0.05
            yaw = float(np.interp(s, np.arange(len(route)), np.unwrap(heading)))
            drift = 0.12 * np.sin(np.pi * t / 3) * np.array([-np.sin(yaw), np.cos(yaw)])  # off the plan, sideways
            xy = np.array([np.interp(s, np.arange(len(route)), route[:, k]) for k in range(2)]) + drift
            rec.put("/tf", tf_message(ns, "odom", "base_footprint", (*xy, 0.0), yaw_matrix(yaw)), ns)
            roll = t * SPEED / WHEEL_RADIUS
            rec.put("/joint_states", joint_state(ns, ["wheel_left_joint", "wheel_right_joint"], [roll, roll]), ns)
            v3 = T["geometry_msgs/msg/Vector3"]
            rec.put("/odom", T["nav_msgs/msg/Odometry"](
                header=header(ns, "odom"), child_frame_id="base_footprint",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose((*xy, 0.0), yaw_matrix(yaw)),
                                                               covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=v3(x=SPEED, y=0.0, z=0.0), angular=v3(x=0., y=0., z=0.)),
                    covariance=np.zeros(36))), ns)
            if step % 6 == 0:  # 5 Hz, from the scanner's position
                origin = xy + yaw_matrix(yaw)[:2, :2] @ np.array([-0.032, 0.0])
                ranges, intensities = laser_ranges(cells, reflectivity, origin, angles + yaw)
                rec.put("/scan", T["sensor_msgs/msg/LaserScan"](
                    header=header(ns, "base_scan"), angle_min=-np.pi, angle_max=np.pi - np.pi / 180,
                    angle_increment=np.pi / 180, time_increment=0.0, scan_time=0.2, range_min=0.12,
                    range_max=3.5, ranges=ranges, intensities=intensities), ns)
    return NavigationRun(path, route)


# ------------------------------------------------------------------------------------------------ table top

CAMERA_EYE, CAMERA_TARGET = np.array([0.22, -0.12, 0.78]), np.array([0.72, 0.06, 0.0])
IMAGE_SIZE, FOCAL_PX = (320, 240), 300.0
TABLE = (0.2, 1.25, -0.6, 0.6)  # x0, x1, y0, y1 of the top, at z = 0
BOXES = [((0.62, -0.16, 0.05), (0.1, 0.1, 0.1), (0.85, 0.2, 0.15)),  # centre, size, sRGB colour
         ((0.86, 0.2, 0.04), (0.16, 0.08, 0.08), (0.15, 0.45, 0.85)),
         ((0.98, -0.2, 0.025), (0.12, 0.18, 0.05), (0.95, 0.75, 0.1))]
CYLINDERS = [((0.7, 0.12, 0.0, 0.16), 0.04, (0.2, 0.65, 0.3))]  # (x, y, z0, z1), radius, colour
HOME = np.array([-1.35, -1.9, 2.0, -1.7, -1.57, 0.0])
REACH = np.array([-0.25, -1.05, 1.55, -2.05, -1.57, 0.0])  # the gripper above the red box


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation of a ROS optical frame (z forward, x right, y down) at ``eye`` looking at ``target``."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def ray_cast_table(eye: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each unit ray (n, 3) to the table scene (inf: nothing) and the shaded sRGB colour there."""
    n = len(directions)
    best, normal, color = np.full(n, np.inf), np.zeros((n, 3)), np.zeros((n, 3))

    def take(t: np.ndarray, nrm: np.ndarray, rgb: Any) -> None:
        closer = (t > 1e-6) & (t < best)
        best[closer], normal[closer], color[closer] = t[closer], nrm[closer], np.broadcast_to(rgb, (n, 3))[closer]

    with np.errstate(divide="ignore", invalid="ignore"):
        t = -eye[2] / directions[:, 2]
        hit = eye + t[:, None] * directions
        x0, x1, y0, y1 = TABLE
        on = (hit[:, 0] > x0) & (hit[:, 0] < x1) & (hit[:, 1] > y0) & (hit[:, 1] < y1)
        checker = ((np.floor(hit[:, 0] / 0.1) + np.floor(hit[:, 1] / 0.1)) % 2)[:, None]
        take(np.where(on, t, np.inf), np.tile([0.0, 0.0, 1.0], (n, 1)), 0.78 + 0.06 * checker * [1, 0.8, 0.6])
        for centre, size, rgb in BOXES:  # slabs
            lo = (np.array(centre) - np.array(size) / 2 - eye) / directions
            hi = (np.array(centre) + np.array(size) / 2 - eye) / directions
            near, far = np.minimum(lo, hi), np.maximum(lo, hi)
            t = near.max(axis=1)
            axis = near.argmax(axis=1)
            nrm = np.zeros((n, 3))
            nrm[np.arange(n), axis] = -np.sign(directions[np.arange(n), axis])
            take(np.where(t < far.min(axis=1), t, np.inf), nrm, rgb)
        for (cx, cy, z0, z1), radius, rgb in CYLINDERS:
            o = eye[:2] - (cx, cy)
            a, b = (directions[:, :2] ** 2).sum(1), 2 * (o * directions[:, :2]).sum(1)
            t = (-b - np.sqrt(b * b - 4 * a * (o @ o - radius**2))) / (2 * a)
            z = eye[2] + t * directions[:, 2]
            side = np.concatenate([(eye[:2] + t[:, None] * directions[:, :2] - (cx, cy)) / radius, np.zeros((n, 1))], 1)
            take(np.where((z > z0) & (z < z1), t, np.inf), side, rgb)
            t = (z1 - eye[2]) / directions[:, 2]
            top = np.linalg.norm(eye[:2] + t[:, None] * directions[:, :2] - (cx, cy), axis=1) < radius
            take(np.where(top, t, np.inf), np.tile([0.0, 0.0, 1.0], (n, 1)), rgb)
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    return best, np.clip(color * (0.55 + 0.45 * np.clip(normal @ light, 0, 1))[:, None], 0, 1)


def camera_view() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The head camera's picture (rows, columns, 3) uint8, the points it sees in its optical frame (rows, cols, 3;
    NaN where nothing) and its rotation in the robot's base frame."""
    width, height = IMAGE_SIZE
    R = look_at(CAMERA_EYE, CAMERA_TARGET)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.stack([(u - (width - 1) / 2) / FOCAL_PX, (v - (height - 1) / 2) / FOCAL_PX, np.ones_like(u)], -1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    distance, rgb = ray_cast_table(CAMERA_EYE, rays.reshape(-1, 3) @ R.T)
    background = np.array([0.42, 0.44, 0.47])  # the floor far below the table
    picture = np.where(np.isfinite(distance)[:, None], rgb, background).reshape(height, width, 3)
    points = (rays * distance.reshape(height, width, 1))
    points[~np.isfinite(distance).reshape(height, width)] = np.nan
    return (picture * 255 + 0.5).astype(np.uint8), points, R


def colored_cloud(ns: int, points: np.ndarray, picture: np.ndarray) -> Any:
    """A PointCloud2 of the valid points with x, y, z and packed rgb (little endian, 16 bytes a point)."""
    valid = np.isfinite(points[..., 0])
    xyz, rgb = points[valid].astype("<f4"), picture[valid].astype(np.uint32)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    data = np.concatenate([xyz.view(np.uint32), packed[:, None]], axis=1).astype("<u4")
    fields = [T["sensor_msgs/msg/PointField"](name=name, offset=4 * k, datatype=7, count=1)
              for k, name in enumerate(("x", "y", "z", "rgb"))]
    return T["sensor_msgs/msg/PointCloud2"](header=header(ns, "camera_color_optical_frame"), height=1,
                                            width=len(xyz), fields=fields, is_bigendian=False, point_step=16,
                                            row_step=16 * len(xyz), data=data.view(np.uint8).ravel(), is_dense=True)


def camera_info(ns: int) -> Any:
    width, height = IMAGE_SIZE
    cx, cy = (width - 1) / 2, (height - 1) / 2
    K = np.array([FOCAL_PX, 0, cx, 0, FOCAL_PX, cy, 0, 0, 1])
    P = np.array([FOCAL_PX, 0, cx, 0, 0, FOCAL_PX, cy, 0, 0, 0, 1, 0])
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(ns, "camera_color_optical_frame"), height=height, width=width, distortion_model="plumb_bob",
        d=np.zeros(5), k=K, r=np.eye(3).ravel(), p=P, binning_x=0, binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def planned_reach(start: np.ndarray, goal: np.ndarray, points: int = 20, seconds: float = 3.0) -> Any:
    """A DisplayTrajectory from ``start`` to ``goal`` (smooth in joint space), starting at ``start``."""
    s = np.linspace(0.0, 1.0, points)
    smooth = 3 * s**2 - 2 * s**3
    duration = T["builtin_interfaces/msg/Duration"]
    trajectory = T["trajectory_msgs/msg/JointTrajectory"](header=header(0, "base_link"), joint_names=UR5_JOINTS,
                                                          points=[T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=start + k * (goal - start), velocities=np.zeros(0), accelerations=np.zeros(0), effort=np.zeros(0),
        time_from_start=duration(sec=int(t * seconds), nanosec=int(t * seconds % 1 * S)))
        for k, t in zip(smooth, s, strict=True)])
    empty = T["trajectory_msgs/msg/MultiDOFJointTrajectory"](header=header(0, ""), joint_names=[], points=[])
    state = T["moveit_msgs/msg/RobotState"](
        joint_state=joint_state(0, UR5_JOINTS, start),
        multi_dof_joint_state=T["sensor_msgs/msg/MultiDOFJointState"](header=header(0, ""), joint_names=[],
                                                                      transforms=[], twist=[], wrench=[]),
        attached_collision_objects=[], is_diff=False)
    return T["moveit_msgs/msg/DisplayTrajectory"](model_id="ur5", trajectory_start=state, trajectory=[
        T["moveit_msgs/msg/RobotTrajectory"](joint_trajectory=trajectory, multi_dof_joint_trajectory=empty)])


def write_tabletop_session(path: Path, *, plan: bool = True, seconds: float = 1.0) -> Path:
    """Write the table-top session (see the module docstring) to ``path``: the arm holds :data:`HOME`; the camera
    publishes at 2 Hz; with ``plan`` a reach to above the red box is planned after 0.2 s."""
    picture, points, R = camera_view()
    cloud_points = points[::2, ::2]  # the depth stream has half the colour stream's resolution
    with SessionWriter(path) as writer:
        rec = Recording(writer)
        rec.put("/tf_static", tf_message(T0, "base_link", "camera_color_optical_frame", CAMERA_EYE, R), T0,
                latched=True)
        height, width, _ = picture.shape
        for step in range(int(seconds * 10) + 1):
            ns = T0 + step * S // 10
            rec.put("/joint_states", joint_state(ns, UR5_JOINTS, HOME), ns)
            if step % 5 == 0:
                rec.put("/camera/color/camera_info", camera_info(ns), ns)
                rec.put("/camera/color/image_raw", T["sensor_msgs/msg/Image"](
                    header=header(ns, "camera_color_optical_frame"), height=height, width=width, encoding="rgb8",
                    is_bigendian=False, step=3 * width, data=picture.ravel()), ns)
                rec.put("/camera/depth/points", colored_cloud(ns, cloud_points, picture[::2, ::2]), ns)
            if plan and step == 2:
                rec.put("/display_planned_path", planned_reach(HOME, REACH), ns)
    return path


# ------------------------------------------------------------------------------------------------ replay, figure

def replay(session: Path, **planning: Any) -> Any:
    """Plan ``session``'s scene and build it in a fresh file, leaving camera and lights to the example's
    ``finish``; returns the :class:`~apollo_blender_core.blender.replay_scene.ReplayResult`."""
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.scene_plan import plan_scene

    return apply_scene_plan(plan_scene(session, camera="none", look="none", ground_z=None, **planning))


def _png_pixels(path: Path) -> np.ndarray:
    """(rows, columns, 4) float sRGB pixels of a PNG, bottom row first (Blender's order)."""
    import bpy

    image = bpy.data.images.load(str(path), check_existing=False)
    width, height = image.size
    pixels = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    return pixels.reshape(height, width, 4)


def _fit(pixels: np.ndarray, rows: int, columns: int) -> np.ndarray:
    """``pixels`` resampled to (rows, columns) by the nearest pixel."""
    r = (np.arange(rows) + 0.5) * pixels.shape[0] / rows
    c = (np.arange(columns) + 0.5) * pixels.shape[1] / columns
    return pixels[r.astype(int)][:, c.astype(int)]


def finish_beside(script: str, camera: Any, recorded_rgba: np.ndarray, *, hide: Any = None,
                  frame: int | None = None) -> None:
    """Render the scene through ``camera`` (a camera made from a CameraInfo) and put the picture beside
    ``recorded_rgba`` (rows, columns, 4 sRGB bytes, bottom row first) on a white figure: the command line of
    :func:`example_support.finish`; ``hide``: a collection left out of the render (the image's own plane)."""
    import bpy

    from apollo_blender_core.blender.displays import use_camera
    from apollo_blender_core.blender.render import render_still
    from apollo_blender_core.blender.scene import PAPER_BACKGROUND_RGB, add_lighting, save_blend, set_world_color

    args = figure_arguments(script)
    scene = bpy.context.scene
    workbench = args.engine.lower() == "workbench"
    add_lighting("studio")
    set_world_color(PAPER_BACKGROUND_RGB, strength=1.0 if workbench else 0.35)
    if hide is not None:
        hide.hide_render = True
    use_camera(scene, camera)
    if args.blend or not args.render:
        print(f"saved {save_blend(args.blend or Path.cwd() / f'{Path(script).stem}.blend')}")
    if not args.render:
        return
    width, height = (int(v) for v in args.resolution.lower().split("x"))
    margin = max(2, width // 40)
    columns = (width - 3 * margin) // 2
    rows = min(height - 2 * margin, round(columns * scene.render.resolution_y / scene.render.resolution_x))
    columns = round(rows * scene.render.resolution_x / scene.render.resolution_y)
    with tempfile.TemporaryDirectory() as folder:
        view = render_still(Path(folder) / "view.png", frame=frame, engine=args.engine, resolution=(columns, rows),
                            samples=args.samples, transparent=not workbench, quality=args.quality)
        rendered = _png_pixels(view)
    figure = np.ones((height, width, 4), np.float32)
    top, gap = (height - rows) // 2, (width - 2 * columns) // 3
    recorded = _fit(np.asarray(recorded_rgba, np.float32) / 255.0, rows, columns)
    for k, panel in enumerate((rendered, recorded)):
        left = gap + k * (columns + gap)
        alpha = panel[..., 3:4]
        figure[top - 1:top + rows + 1, left - 1:left + columns + 1, :3] = 0.6  # a thin grey frame
        figure[top:top + rows, left:left + columns, :3] = panel[..., :3] * alpha + (1 - alpha)
    image = bpy.data.images.new("figure", width=width, height=height)
    image.pixels.foreach_set(figure.ravel())
    image.filepath_raw = str(Path(args.render).resolve())
    image.file_format = "PNG"
    image.save()
    print(f"rendered {image.filepath_raw}")
