"""A bounded synthetic ROS 2 load for the recorder's tests and benchmark: ``python -m
apollo_blender_ros.testing.synthetic_traffic --help``.

It creates the publishers, waits (with a timeout) until each one has matched a subscriber, then publishes at the
requested rates for ``--duration`` seconds and prints one JSON line with what it sent *after matching*, per
topic: that is the exact count a lossless recorder must hold. Messages are serialised once (markers) or
patched in place (joint states, TF) so the generator itself stays cheap. Call :func:`isolate_ros_network` (or run
under an isolated environment) before using it: everything stays on loopback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from apollo_blender_ros.testing.synthetic_displays import DISPLAY_STREAMS, UR5_JOINTS, DisplaySizes, display_message


def _qos(*, reliable: bool = True, latched: bool = False, depth: int = 1000) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


@dataclass
class Stream:
    """One periodic publisher: ``make(i)`` returns the i-th message (object or raw bytes)."""

    topic: str
    publisher: Any
    rate_hz: float
    make: Any
    start_s: float = 0.0
    sent: int = 0
    failed: int = 0
    matched: bool = False
    next_due: float = 0.0
    index: int = field(default=0)


def marker_array_bytes(n_markers: int, n_points: int) -> bytes:
    """One serialised MarkerArray of ``n_markers`` LINE_STRIPs with ``n_points`` points each."""
    from geometry_msgs.msg import Point
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    array = MarkerArray()
    for k in range(n_markers):
        m = Marker()
        m.header.frame_id = "base_link"
        m.ns = "strips"
        m.id = k
        m.type = Marker.LINE_STRIP
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = 0.01
        m.color.r, m.color.a = 1.0, 1.0
        m.points = [Point(x=0.01 * j, y=0.01 * k, z=math.sin(j * 0.1)) for j in range(n_points)]
        array.markers.append(m)
    return bytes(serialize_message(array))


def _display_kind_rate(text: str) -> tuple[str, float]:
    kind, _, rate = text.partition("=")
    if kind not in DISPLAY_STREAMS:
        raise argparse.ArgumentTypeError(f"unknown display kind {kind!r}; known: {', '.join(DISPLAY_STREAMS)}")
    try:
        return kind, float(rate or 0.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--display {text!r}: the rate after '=' must be a number") from None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="synthetic_traffic", description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=5.0, help="seconds of publishing after matching")
    parser.add_argument("--joint-rate", type=float, default=1000.0, help="JointState Hz per publisher (0 = none)")
    parser.add_argument("--split-joints", action="store_true",
                        help="two JointState publishers with disjoint joint subsets; the second is best-effort")
    parser.add_argument("--marker-array-rate", type=float, default=30.0, help="MarkerArray Hz (0 = none)")
    parser.add_argument("--marker-array-size", type=int, nargs=2, default=(100, 50), metavar=("MARKERS", "POINTS"))
    parser.add_argument("--marker-rate", type=float, default=0.0, help="single Marker Hz on /visualization_marker")
    parser.add_argument("--tf-rate", type=float, default=0.0, help="/tf Hz (needs tf2_msgs)")
    parser.add_argument("--tf-static", action="store_true", help="one latched /tf_static message")
    parser.add_argument("--description", help="URDF file published once, latched, on /robot_description")
    parser.add_argument("--late-topic", help="a Marker topic whose publisher appears only after --late-after s")
    parser.add_argument("--late-after", type=float, default=1.0)
    parser.add_argument("--late-rate", type=float, default=20.0)
    parser.add_argument("--display", action="append", default=[], type=_display_kind_rate, metavar="KIND=HZ",
                        help=f"a display stream ({', '.join(DISPLAY_STREAMS)}); map is published once, latched")
    parser.add_argument("--scan-rays", type=int, default=DisplaySizes.scan_rays)
    parser.add_argument("--cloud-points", type=int, default=DisplaySizes.cloud_points)
    parser.add_argument("--unawaited", action="append", default=[], metavar="TOPIC",
                        help="publish on TOPIC without waiting for a subscriber (a topic the recorder should skip)")
    parser.add_argument("--match-timeout", type=float, default=20.0, help="most seconds to wait for subscribers")
    parser.add_argument("--linger-file", help="after the report, keep the publishers alive until this file exists "
                        "(max --match-timeout s): with shared-memory transport a sample the subscriber has not "
                        "taken yet is lost when its publisher goes away")
    parser.add_argument("--go-dir", help="also wait, per topic, for the file GO_DIR/<topic with / as _>.go (made by "
                        "a test once the subscriber side reports the match, so no message races discovery)")
    args = parser.parse_args(argv)

    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker

    rclpy.init()
    node = Node("apollo_synthetic_traffic")
    streams: list[Stream] = []
    latched: list[tuple[str, Any]] = []
    try:
        if args.description:
            pub = node.create_publisher(String, "/robot_description", _qos(latched=True, depth=1))
            with open(args.description, encoding="utf-8") as handle:
                pub.publish(String(data=handle.read()))
            latched.append(("/robot_description", pub))
        if args.joint_rate > 0:
            subsets = [UR5_JOINTS[:3], UR5_JOINTS[3:]] if args.split_joints else [UR5_JOINTS]
            for k, names in enumerate(subsets):
                pub = node.create_publisher(JointState, "/joint_states", _qos(reliable=k == 0))
                msg = JointState(name=list(names), position=[0.0] * len(names))

                def make_js(i: int, msg: Any = msg) -> Any:
                    now = time.time_ns()
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
                    msg.position = [math.sin(i * 1e-3 + j) for j in range(len(msg.name))]
                    return msg

                streams.append(Stream(f"/joint_states#{k}", pub, args.joint_rate, make_js))
        if args.marker_array_rate > 0:
            from visualization_msgs.msg import MarkerArray

            data = marker_array_bytes(*args.marker_array_size)
            pub = node.create_publisher(MarkerArray, "/visualization_marker_array", _qos(depth=100))
            streams.append(Stream("/visualization_marker_array", pub, args.marker_array_rate, lambda i, d=data: d))
        if args.marker_rate > 0:
            pub = node.create_publisher(Marker, "/visualization_marker", _qos())
            marker = Marker(ns="single", type=Marker.SPHERE, action=Marker.ADD)
            marker.header.frame_id = "base_link"
            marker.scale.x = marker.scale.y = marker.scale.z = 0.05
            marker.color.a = 1.0

            def make_marker(i: int, m: Any = marker) -> Any:
                m.id = i % 10
                m.pose.position.x = 0.001 * i
                return m

            streams.append(Stream("/visualization_marker", pub, args.marker_rate, make_marker))
        if args.tf_rate > 0 or args.tf_static:
            from geometry_msgs.msg import TransformStamped
            from tf2_msgs.msg import TFMessage

            if args.tf_static:
                pub = node.create_publisher(TFMessage, "/tf_static", _qos(latched=True, depth=1))
                t = TransformStamped()
                t.header.frame_id, t.child_frame_id = "world", "base_link"
                t.transform.translation.z = 0.5
                t.transform.rotation.w = 1.0
                pub.publish(TFMessage(transforms=[t]))
                latched.append(("/tf_static", pub))
            if args.tf_rate > 0:
                pub = node.create_publisher(TFMessage, "/tf", _qos(depth=100))
                moving = TransformStamped()
                moving.header.frame_id, moving.child_frame_id = "base_link", "tool"
                moving.transform.rotation.w = 1.0
                tf_msg = TFMessage(transforms=[moving])

                def make_tf(i: int, m: Any = tf_msg) -> Any:
                    tr = m.transforms[0]
                    tr.header.stamp.sec, tr.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
                    tr.transform.translation.x = 0.001 * i
                    return m

                streams.append(Stream("/tf", pub, args.tf_rate, make_tf))

        sizes = DisplaySizes(scan_rays=args.scan_rays, cloud_points=args.cloud_points)
        for kind, rate in args.display:
            topic = DISPLAY_STREAMS[kind][0]
            first = display_message(kind, 0, sizes)
            if kind == "map":
                pub = node.create_publisher(type(first), topic, _qos(latched=True, depth=1))
                pub.publish(first)
                latched.append((topic, pub))
                continue
            pub = node.create_publisher(type(first), topic, _qos(depth=100))
            streams.append(Stream(topic, pub, rate, lambda i, k=kind: display_message(k, i, sizes)))
        if latched:
            print(json.dumps({"latched": [topic for topic, _ in latched]}), flush=True)

        def go(topic: str) -> bool:
            if args.go_dir is None or topic in args.unawaited:
                return True
            return os.path.exists(os.path.join(args.go_dir, topic.split("#")[0].replace("/", "_") + ".go"))

        def ready(s: Stream) -> bool:
            return s.publisher.get_subscription_count() >= 1 and go(s.topic)

        # wait until every publisher present now has matched a subscriber (and the subscriber said so)
        deadline = time.monotonic() + args.match_timeout
        everything = [s.publisher for s in streams if s.topic not in args.unawaited] + [p for _, p in latched]
        while any(p.get_subscription_count() < 1 for p in everything) or not all(go(s.topic) for s in streams):
            if time.monotonic() > deadline:
                missing = [s.topic for s in streams if not ready(s) and s.topic not in args.unawaited]
                missing += [t for t, p in latched if p.get_subscription_count() < 1]
                print(json.dumps({"error": f"no subscriber matched {missing} within {args.match_timeout} s"}),
                      flush=True)
                return 3
            time.sleep(0.01)
        print(json.dumps({"ready": True}), flush=True)

        begin = time.monotonic()
        for s in streams:
            s.matched = True
            s.next_due = begin
        late: Stream | None = None
        while True:
            now = time.monotonic()
            if now - begin >= args.duration:
                break
            if args.late_topic and late is None and now - begin >= args.late_after:
                pub = node.create_publisher(Marker, args.late_topic, _qos(depth=100))
                late_marker = Marker(ns="late", type=Marker.CUBE, action=Marker.ADD)
                late_marker.header.frame_id = "base_link"
                late_marker.scale.x = late_marker.scale.y = late_marker.scale.z = 0.1
                late_marker.color.a = 1.0
                late = Stream(args.late_topic, pub, args.late_rate, lambda i, m=late_marker: m)
                streams.append(late)
            next_wake = now + 0.05
            for s in streams:
                if not s.matched:
                    if ready(s):
                        s.matched, s.next_due = True, now
                    continue
                # catch up on every message that is due (a lagging loop sends a burst, not fewer messages);
                # the burst is bounded so that a rate faster than publishing ("max rate") still ends on time
                burst = 0
                while s.next_due <= now and burst < 1000:
                    burst += 1
                    try:
                        s.publisher.publish(s.make(s.index))
                        s.sent += 1
                    except RCLError:  # a reliable writer whose history is full of unacknowledged messages
                        s.failed += 1
                    s.index += 1
                    s.next_due += 1.0 / s.rate_hz
                next_wake = min(next_wake, s.next_due)
            delay = next_wake - time.monotonic()
            if delay > 0:
                time.sleep(delay)

        sent: dict[str, int] = {}
        for s in streams:
            topic = s.topic.split("#")[0]
            sent[topic] = sent.get(topic, 0) + s.sent
        for topic, _ in latched:
            sent[topic] = 1
        report = {"sent": sent, "duration_s": time.monotonic() - begin,
                  "publish_failed": sum(s.failed for s in streams),
                  "late_matched": bool(late and late.matched)}
        print(json.dumps(report), flush=True)
        if args.linger_file:
            linger_until = time.monotonic() + args.match_timeout
            while not os.path.exists(args.linger_file) and time.monotonic() < linger_until:
                time.sleep(0.02)
        # keep the latched publishers and the endpoints alive until the reliable backlog is acknowledged
        for s in streams:
            if hasattr(s.publisher, "wait_for_all_acked"):
                s.publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
