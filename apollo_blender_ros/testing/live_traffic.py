"""A bounded robot for the live tests and benchmark: ``python -m apollo_blender_ros.testing.live_traffic --help``.

Publishes a latched ``/robot_description`` (at the start, or only after ``--description-after`` seconds), joint
states whose header stamp is the publish time and whose positions are a known function of their index
(:func:`joint_positions`), ``/tf`` moving the robot's base, and MarkerArrays whose first marker carries the
publish time, and, with ``--showcase-rate``, a MarkerArray of one marker of every type
(:func:`showcase_markers`), a point cloud and a laser scan (in ``map`` unless ``--showcase-frame``). It waits
until every publisher has matched a subscriber (and, with ``--go-file``, until that file exists), publishes for
``--duration`` seconds and prints one JSON line: what it sent per topic. Run it in an isolated ROS environment
(:func:`apollo_blender_ros.isolation.isolate_ros_network`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from apollo_blender_ros.testing.synthetic_displays import UR5_JOINTS

_STAMP = struct.Struct("<iI")
#: Offset of the first marker's header stamp in a serialised MarkerArray (4 bytes encapsulation, 4 the length).
MARKER_ARRAY_STAMP_OFFSET = 8


def joint_positions(index: int, count: int) -> list[float]:
    """The positions of the ``index``-th joint state (``count`` joints): slow sines, distinct per joint."""
    return [0.8 * math.sin(0.002 * index + 0.7 * j) for j in range(count)]


def base_x(index: int) -> float:
    """The base's x (metres) in the ``index``-th ``/tf`` message (world -> base_link)."""
    return 0.0005 * index


def stamped(data: bytes, now_ns: int) -> bytes:
    """A serialised MarkerArray with its first marker's header stamp set to ``now_ns``."""
    sec, nanosec = divmod(now_ns, 1_000_000_000)
    return data[:MARKER_ARRAY_STAMP_OFFSET] + _STAMP.pack(sec, nanosec) + data[MARKER_ARRAY_STAMP_OFFSET + 8:]


#: The showcase topics: every marker type, a point cloud, a laser scan.
SHOWCASE_MARKERS, SHOWCASE_POINTS, SHOWCASE_SCAN = "/showcase/markers", "/showcase/points", "/showcase/scan"


def showcase_markers(variant: int, mesh_uri: str, frame: str = "map") -> Any:
    """A MarkerArray with one marker of every type (ids 0..11 = the type) in ``frame``; poses, sizes, points and text
    depend on ``variant``; per-point colours on the CUBE_LIST, the MESH_RESOURCE showing ``mesh_uri``."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    v = 0.1 * variant
    markers = []
    for kind in range(12):
        m = Marker(ns="showcase", id=kind, type=kind, action=Marker.ADD)
        m.header.frame_id = frame
        m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.6 * kind, v, 0.2
        yaw = 0.3 + v
        m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        m.scale.x, m.scale.y, m.scale.z = 0.1 + v, 0.2, 0.3
        m.color.r, m.color.g, m.color.b, m.color.a = 0.2, 0.5, 0.8, 1.0
        if kind in (Marker.LINE_STRIP, Marker.LINE_LIST, Marker.CUBE_LIST, Marker.SPHERE_LIST, Marker.POINTS,
                    Marker.TRIANGLE_LIST):
            m.scale.x = 0.03
            m.points = [Point(x=0.1 * k, y=0.05 * (k % 2) + v, z=0.02 * k * k) for k in range(6)]
        if kind == Marker.CUBE_LIST:
            m.colors = [ColorRGBA(r=k / 6, g=1.0 - k / 6, b=0.5, a=1.0) for k in range(6)]
        if kind == Marker.TRIANGLE_LIST:
            m.scale.x, m.scale.y, m.scale.z = 2.0, 1.0, 1.5
        m.text = f"live {variant}" if kind == Marker.TEXT_VIEW_FACING else ""
        m.mesh_resource = mesh_uri if kind == Marker.MESH_RESOURCE else ""
        markers.append(m)
    return MarkerArray(markers=markers)


def showcase_display(kind: str, variant: int, frame: str = "map") -> Any:
    """The ``variant``-th cloud (``kind`` ``cloud``) or scan (``scan``) of the synthetic displays, in ``frame``."""
    from apollo_blender_ros.testing.synthetic_displays import DisplaySizes, display_message

    message = display_message(kind, variant, DisplaySizes(scan_rays=90, cloud_points=300))
    message.header.frame_id = frame
    return message


def write_robot(folder: Path) -> tuple[Path, str, Path]:
    """Write a small six-joint arm (the joints of :data:`UR5_JOINTS`, its tool a ``package://`` STL mesh) as the
    package ``live_test_description`` under ``folder``; returns (URDF file, package name, package folder)."""
    import trimesh

    package = folder / "live_test_description"
    (package / "meshes").mkdir(parents=True, exist_ok=True)
    (package / "urdf").mkdir(exist_ok=True)
    trimesh.creation.box((0.05, 0.05, 0.02)).export(package / "meshes" / "tool.stl")
    links = ["base_link"] + [f"link{i}" for i in range(1, len(UR5_JOINTS) + 1)]
    axes = ["0 0 1", "0 1 0", "0 1 0", "0 1 0", "0 0 1", "0 1 0"]
    parts = ['<robot name="live_arm">']
    for i, link in enumerate(links):
        shape = ('<mesh filename="package://live_test_description/meshes/tool.stl"/>' if i == len(links) - 1
                 else '<box size="0.06 0.06 0.2"/>')
        parts.append(f'<link name="{link}"><visual><origin xyz="0 0 0.1"/><geometry>{shape}</geometry></visual>'
                     '</link>')
    for i, name in enumerate(UR5_JOINTS):
        parts.append(f'<joint name="{name}" type="revolute"><parent link="{links[i]}"/><child link="{links[i + 1]}"/>'
                     f'<origin xyz="0 0 0.2" rpy="0 0 0.3"/><axis xyz="{axes[i]}"/>'
                     '<limit lower="-6.3" upper="6.3" effort="1" velocity="1"/></joint>')
    parts.append("</robot>")
    urdf = package / "urdf" / "live_arm.urdf"
    urdf.write_text("\n".join(parts), encoding="utf-8")
    return urdf, package.name, package


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="live traffic", description=__doc__.split("\n\n")[0])
    parser.add_argument("--description", help="URDF file published latched on /robot_description")
    parser.add_argument("--description-after", type=float, default=0.0, metavar="S",
                        help="publish the description only after S seconds of streaming (default: at once)")
    parser.add_argument("--duration", type=float, default=3.0, help="seconds of publishing")
    parser.add_argument("--joint-rate", type=float, default=1000.0, help="JointState Hz on /joint_states")
    parser.add_argument("--tf-rate", type=float, default=0.0, help="/tf Hz (world -> base_link)")
    parser.add_argument("--marker-array-rate", type=float, default=0.0, help="MarkerArray Hz")
    parser.add_argument("--marker-array-size", type=int, nargs=2, default=(20, 20), metavar=("MARKERS", "POINTS"))
    parser.add_argument("--showcase-rate", type=float, default=0.0, metavar="HZ",
                        help=f"every marker type on {SHOWCASE_MARKERS}, a cloud and a scan, at HZ")
    parser.add_argument("--showcase-variants", type=int, default=5, metavar="N",
                        help="the showcase changes for its first N messages, then repeats the last (default: 5)")
    parser.add_argument("--showcase-mesh", default="", metavar="URI", help="the showcase MESH_RESOURCE's mesh")
    parser.add_argument("--showcase-frame", default="map", help="the showcase's frame (default: map)")
    parser.add_argument("--go-file", help="also wait until this file exists before publishing")
    parser.add_argument("--match-timeout", type=float, default=30.0)
    args = parser.parse_args(argv)

    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from apollo_blender_ros.testing.synthetic_traffic import _qos, marker_array_bytes

    rclpy.init()
    node = Node("apollo_live_traffic")
    try:
        description = None
        if args.description:
            with open(args.description, encoding="utf-8") as handle:
                description = String(data=handle.read())
        description_pub = node.create_publisher(String, "/robot_description", _qos(latched=True, depth=1))
        streams: list[tuple[str, Any, float, Any]] = []
        if args.joint_rate > 0:
            joints = JointState(name=list(UR5_JOINTS), position=[0.0] * len(UR5_JOINTS))

            def make_joints(i: int, now_ns: int, msg: Any = joints) -> Any:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
                msg.position = joint_positions(i, len(msg.name))
                return msg

            pub = node.create_publisher(JointState, "/joint_states", _qos(depth=1000))
            streams.append(("/joint_states", pub, args.joint_rate, make_joints))
        if args.tf_rate > 0:
            from geometry_msgs.msg import TransformStamped
            from tf2_msgs.msg import TFMessage

            moving = TransformStamped()
            moving.header.frame_id, moving.child_frame_id = "world", "base_link"
            moving.transform.rotation.w = 1.0
            tf_msg = TFMessage(transforms=[moving])

            def make_tf(i: int, now_ns: int, msg: Any = tf_msg) -> Any:
                t = msg.transforms[0]
                t.header.stamp.sec, t.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
                t.transform.translation.x = base_x(i)
                return msg

            streams.append(("/tf", node.create_publisher(TFMessage, "/tf", _qos(depth=100)), args.tf_rate, make_tf))
        if args.marker_array_rate > 0:
            data = marker_array_bytes(*args.marker_array_size)
            pub = node.create_publisher(MarkerArray, "/visualization_marker_array", _qos(depth=100))
            streams.append(("/visualization_marker_array", pub, args.marker_array_rate,
                            lambda i, now_ns, d=data: stamped(d, now_ns)))
        if args.showcase_rate > 0:
            from sensor_msgs.msg import LaserScan, PointCloud2

            def variant(i: int) -> int:
                return min(i, int(args.showcase_variants) - 1)

            mesh, frame = args.showcase_mesh, args.showcase_frame
            for topic, msg_class, make in (
                    (SHOWCASE_MARKERS, MarkerArray, lambda i, now_ns: showcase_markers(variant(i), mesh, frame)),
                    (SHOWCASE_POINTS, PointCloud2, lambda i, now_ns: showcase_display("cloud", variant(i), frame)),
                    (SHOWCASE_SCAN, LaserScan, lambda i, now_ns: showcase_display("scan", variant(i), frame))):
                streams.append((topic, node.create_publisher(msg_class, topic, _qos(depth=100)), args.showcase_rate,
                                make))
        if description is not None and args.description_after <= 0:
            description_pub.publish(description)
            description = None

        waiting = [pub for _, pub, _, _ in streams] + ([description_pub] if description is None and args.description
                                                       else [])
        deadline = time.monotonic() + args.match_timeout
        while any(p.get_subscription_count() < 1 for p in waiting) or (
                args.go_file and not os.path.exists(args.go_file)):
            if time.monotonic() > deadline:
                print(json.dumps({"error": f"no subscriber within {args.match_timeout} s"}), flush=True)
                return 3
            time.sleep(0.01)
        print(json.dumps({"ready": True}), flush=True)

        sent = {topic: 0 for topic, _, _, _ in streams}
        begin = time.monotonic()
        due = np.zeros(len(streams))
        while (now := time.monotonic() - begin) < args.duration:
            if description is not None and now >= args.description_after:
                description_pub.publish(description)
                description = None
            for k, (topic, pub, rate, make) in enumerate(streams):
                burst = 0
                while due[k] <= now and burst < 100:  # a late loop catches up in a bounded burst
                    pub.publish(make(sent[topic], time.time_ns()))
                    sent[topic] += 1
                    due[k] += 1.0 / rate
                    burst += 1
            delay = float(due.min()) - (time.monotonic() - begin) if streams else 0.01
            time.sleep(min(max(delay, 0.0), 0.01))
        if args.description:
            sent["/robot_description"] = 1
        print(json.dumps({"sent": sent, "duration_s": time.monotonic() - begin}), flush=True)
        for _, pub, _, _ in streams:
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
