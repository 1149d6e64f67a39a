"""``demo_publisher``: a ROS 2 node that plays a real robot doing something, for the demo and for tests.

Publishes, for a bounded time (``duration_s``):
- ``/robot_description`` (std_msgs/String, RELIABLE + TRANSIENT_LOCAL, depth 1): the UR5e from airo-models, with
  absolute ``file://`` mesh URIs so the recorder can embed the meshes;
- ``/joint_states`` (sensor_msgs/JointState) at ``rate_hz`` (100): a smooth trajectory that starts at rest once
  ``/joint_states`` has a subscriber (or after ``wait_for_subscriber_s``);
- ``/visualization_marker_array`` (visualization_msgs/MarkerArray) at ``marker_rate_hz``: the tool's path as a
  growing LINE_STRIP, a target CUBE and a TEXT_VIEW_FACING label;
- TF when tf2_msgs is importable: ``/tf_static`` (``fixed_frame`` -> root link, and the fixed joints) and ``/tf``
  (the moving joints, as robot_state_publisher does). Without tf2_msgs TF is skipped with a warning and markers
  use the robot's root link as their frame.

Run: ``ros2 run apollo_blender demo_publisher --ros-args -p duration_s:=20.0`` (or the ``demo_publisher``
console script; ``--help`` lists the parameters). Call :func:`apollo_blender_ros.isolation.isolate_ros_network`
first outside a ROS workspace.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from apollo_blender_core.model.transforms import transform_to_xyz_quaternion
from apollo_blender_core.urdd.robots import load_robot
from apollo_blender_ros.demo import demo_robot
from apollo_blender_ros.node_parameters import declare_parameters
from apollo_blender_ros.parameters import as_float, check_no_user_arguments, help_requested, usage_text

try:  # tf2_msgs is not on PyPI: setup builds it locally (tools/build_tf2_msgs.sh); without it TF is skipped.
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the environment
    TFMessage = None

MAX_DURATION_S = 3600.0
PROGRAM = "demo_publisher"
SUMMARY = ("Publish a UR5e (or UR3e) from airo-models moving, with its markers and TF, for a bounded time "
           "(also 'ros2 run apollo_blender demo_publisher').")
#: Parameter name -> (default, description).
PARAMETERS: dict[str, tuple[Any, str]] = {
    "robot": ("ur5e", f"the robot: {' or '.join(demo_robot.DEMO_ROBOTS)}"),
    "duration_s": (30.0, f"seconds of motion, then it exits (0.1 to {MAX_DURATION_S:g})"),
    "rate_hz": (100.0, "/joint_states rate (1 to 1000 Hz)"),
    "marker_rate_hz": (10.0, "/visualization_marker_array rate (0.5 to 100 Hz)"),
    "wait_for_subscriber_s": (10.0, "the motion starts when /joint_states has a subscriber, or after this long"),
    "fixed_frame": ("world", "TF frame the robot's root link is attached to; the markers' frame"),
}
MAX_PATH_POINTS = 20_000
LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _transform(T_parent_child: np.ndarray, parent: str, child: str, stamp_ns: int) -> TransformStamped:
    xyz, quaternion_xyzw = transform_to_xyz_quaternion(T_parent_child)
    msg = TransformStamped()
    msg.header.stamp = _stamp(stamp_ns)
    msg.header.frame_id = parent
    msg.child_frame_id = child
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (float(v) for v in xyz)
    rotation = msg.transform.rotation
    rotation.x, rotation.y, rotation.z, rotation.w = (float(v) for v in quaternion_xyzw)
    return msg


class DemoPublisher(Node):  # type: ignore[misc]
    """Publishes the demo robot's description, motion, markers and TF; :attr:`done` once ``duration_s`` passed."""

    def __init__(self) -> None:
        super().__init__("apollo_demo_publisher")
        values = declare_parameters(self, PARAMETERS, PROGRAM)
        robot_name = str(values["robot"])
        requested_s = as_float("duration_s", values["duration_s"])
        self.duration_s = float(np.clip(requested_s, 0.1, MAX_DURATION_S))
        if self.duration_s != requested_s:
            self.get_logger().warning(f"duration_s={requested_s} out of range; using {self.duration_s} s")
        rate_hz = float(np.clip(as_float("rate_hz", values["rate_hz"]), 1.0, 1000.0))
        marker_rate_hz = float(np.clip(as_float("marker_rate_hz", values["marker_rate_hz"]), 0.5, 100.0))
        self.wait_for_subscriber_s = as_float("wait_for_subscriber_s", values["wait_for_subscriber_s"])
        self.fixed_frame = str(values["fixed_frame"])

        self.description = demo_robot.demo_robot_description(robot_name)
        self.robot = load_robot(self.description)
        self.with_tf = TFMessage is not None
        self.marker_frame = self.fixed_frame if self.with_tf else self.robot.root_link
        if not self.with_tf:
            self.get_logger().warning(
                "tf2_msgs is not importable: publishing no TF; markers use the root link "
                f"{self.robot.root_link!r} as their frame (build tf2_msgs with tools/build_tf2_msgs.sh)"
            )
        self.target_xyz = demo_robot.demo_target_position(self.robot)

        self.description_pub = self.create_publisher(String, "/robot_description", LATCHED)
        self.joint_pub = self.create_publisher(JointState, "/joint_states", 100)
        self.marker_pub = self.create_publisher(MarkerArray, "/visualization_marker_array", 10)
        self.tf_pub = self.create_publisher(TFMessage, "/tf", 100) if self.with_tf else None
        self.tf_static_pub = self.create_publisher(TFMessage, "/tf_static", LATCHED) if self.with_tf else None

        self.description_pub.publish(String(data=self.description))
        self.started_ns = self._now_ns()
        self.motion_start_ns: int | None = None
        self.path_points: list[Point] = []
        self.marker_ticks = 0
        self.joint_messages = 0
        self.done = False
        if self.tf_static_pub is not None:
            self._publish_static_tf()
        self.create_timer(1.0 / rate_hz, self._on_joint_tick)
        self.create_timer(1.0 / marker_rate_hz, self._on_marker_tick)
        self.get_logger().info(
            f"publishing {robot_name} ({self.robot.num_dofs} DoF) for {self.duration_s:.1f} s: "
            f"/joint_states at {rate_hz:g} Hz, markers at {marker_rate_hz:g} Hz, TF {'on' if self.with_tf else 'off'}"
        )

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _motion_time_s(self, now_ns: int) -> float | None:
        """Seconds since the motion started; starts it once someone listens (or the wait timed out)."""
        if self.motion_start_ns is None:
            waited_s = (now_ns - self.started_ns) * 1e-9
            if self.joint_pub.get_subscription_count() == 0 and waited_s < self.wait_for_subscriber_s:
                return None
            self.motion_start_ns = now_ns
        t_s = (now_ns - self.motion_start_ns) * 1e-9
        if t_s > self.duration_s:
            self.done = True
            return None
        return t_s

    def _on_joint_tick(self) -> None:
        now_ns = self._now_ns()
        t_s = self._motion_time_s(now_ns)
        if t_s is None:
            return
        positions = demo_robot.demo_joint_positions(t_s)[0]
        msg = JointState()
        msg.header.stamp = _stamp(now_ns)
        msg.name = list(demo_robot.DEMO_JOINT_NAMES)
        msg.position = [float(v) for v in positions]
        self.joint_pub.publish(msg)
        self.joint_messages += 1
        if self.tf_pub is not None and self.joint_messages % 3 == 1:  # ~33 Hz is plenty for TF consumers
            self._publish_moving_tf(t_s, now_ns)

    def _on_marker_tick(self) -> None:
        now_ns = self._now_ns()
        if self.motion_start_ns is None or self.done:
            return
        t_s = (now_ns - self.motion_start_ns) * 1e-9
        q = demo_robot.demo_state_vector(self.robot, [min(t_s, self.duration_s)])
        xyz = demo_robot.end_effector_positions(self.robot, q)[0]
        if len(self.path_points) < MAX_PATH_POINTS:
            self.path_points.append(Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])))
        markers = [self._path_marker(now_ns)]
        if self.marker_ticks % 10 == 0:  # the static ones once a second, so late subscribers get them too
            markers += [self._target_marker(now_ns), self._label_marker(now_ns)]
        self.marker_ticks += 1
        self.marker_pub.publish(MarkerArray(markers=markers))

    def _marker(self, now_ns: int, marker_id: int, marker_type: int) -> Marker:
        marker = Marker()
        marker.header.frame_id = self.marker_frame
        marker.header.stamp = _stamp(now_ns)
        marker.ns = "demo"
        marker.id = marker_id
        marker.type = marker_type
        marker.action = Marker.ADD
        marker.pose.orientation.w = 1.0
        return marker

    def _path_marker(self, now_ns: int) -> Marker:
        marker = self._marker(now_ns, 0, Marker.LINE_STRIP)
        marker.scale.x = 0.008
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 1.0, 0.55, 0.0, 1.0
        marker.points = list(self.path_points)
        return marker

    def _target_marker(self, now_ns: int) -> Marker:
        marker = self._marker(now_ns, 1, Marker.CUBE)
        x, y, z = (float(v) for v in self.target_xyz)
        marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
        marker.scale.x = marker.scale.y = marker.scale.z = 0.06
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.9, 0.1, 0.15, 0.85
        return marker

    def _label_marker(self, now_ns: int) -> Marker:
        marker = self._marker(now_ns, 2, Marker.TEXT_VIEW_FACING)
        marker.pose.position.z = 1.05
        marker.scale.z = 0.07
        # dark text: replay's studio look has a light backdrop
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.12, 0.14, 0.18, 1.0
        marker.text = f"apollo_blender demo: {self.robot.name}"
        return marker

    def _joint_transforms(self, q: np.ndarray, *, moving: bool) -> list[tuple[np.ndarray, str, str]]:
        """(T_parent_child, parent, child) for the fixed (``moving=False``) or the moving joints at state ``q``."""
        T_root_link = np.asarray(self.robot.fk(q))
        index = {name: i for i, name in enumerate(self.robot.link_names)}
        result = []
        for joint in self.robot.joints:
            if (joint.type != "fixed") != moving:
                continue
            T_parent_child = np.linalg.solve(T_root_link[index[joint.parent]], T_root_link[index[joint.child]])
            result.append((T_parent_child, joint.parent, joint.child))
        return result

    def _publish_static_tf(self) -> None:
        now_ns = self._now_ns()
        q0 = np.zeros(self.robot.num_dofs)
        transforms = [_transform(np.eye(4), self.fixed_frame, self.robot.root_link, now_ns)]
        transforms += [_transform(T, p, c, now_ns) for T, p, c in self._joint_transforms(q0, moving=False)]
        assert self.tf_static_pub is not None
        self.tf_static_pub.publish(TFMessage(transforms=transforms))

    def _publish_moving_tf(self, t_s: float, now_ns: int) -> None:
        q = demo_robot.demo_state_vector(self.robot, [t_s])[0]
        transforms = [_transform(T, p, c, now_ns) for T, p, c in self._joint_transforms(q, moving=True)]
        assert self.tf_pub is not None
        self.tf_pub.publish(TFMessage(transforms=transforms))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``demo_publisher``: spin until ``duration_s`` of motion has been published or SIGINT.
    ``args`` excludes the program name (default: ``sys.argv``); ``--help`` prints the parameters and exits 0."""
    from rclpy.executors import ExternalShutdownException

    from apollo_blender_core.errors import ApolloBlenderError

    argv = list(args) if args is not None else sys.argv[1:]
    if help_requested(argv):
        print(usage_text(PROGRAM, SUMMARY, PARAMETERS, "-p duration_s:=20.0 -p rate_hz:=200.0"))
        return 0
    try:
        check_no_user_arguments(argv, PROGRAM)
    except ApolloBlenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    rclpy.init(args=list(args) if args is not None else None)
    node: Any = None
    try:
        node = DemoPublisher()
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
        node.get_logger().info(f"done: {node.joint_messages} joint states, {len(node.path_points)} path points")
        return 0
    except ApolloBlenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
