"""The demo publisher as a real ROS 2 process, heard by a real rclpy subscriber on the isolated loopback network."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 wheels)")
pytest.importorskip("airo_models", reason="needs the demo robot package airo-models")

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from apollo_blender_ros.demo import demo_robot  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RUN_PUBLISHER = "import sys; from apollo_blender_ros.demo.publisher import main; sys.exit(main())"
# the publisher as it runs where tf2_msgs is not installed (it is not on PyPI)
RUN_PUBLISHER_WITHOUT_TF2 = "import sys; sys.modules['tf2_msgs'] = None; " + RUN_PUBLISHER


@pytest.mark.parametrize("publisher_has_tf2", [True, False], ids=["with-tf2_msgs", "without-tf2_msgs"])
def test_demo_publisher_publishes_description_motion_markers_and_tf(
    ros_env: dict[str, str], publisher_has_tf2: bool
) -> None:
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        TFMessage = None
    if TFMessage is None and not publisher_has_tf2:
        pytest.skip("without tf2_msgs here the first case already covers a publisher without TF")
    rclpy.init()
    node = rclpy.create_node("demo_publisher_listener")
    received: dict[str, list[object]] = {"description": [], "joints": [], "markers": [], "tf_static": [], "tf": []}
    node.create_subscription(String, "/robot_description", received["description"].append, LATCHED)
    node.create_subscription(JointState, "/joint_states", received["joints"].append, 1000)
    node.create_subscription(MarkerArray, "/visualization_marker_array", received["markers"].append, 100)
    if TFMessage is not None:
        node.create_subscription(TFMessage, "/tf_static", received["tf_static"].append, LATCHED)
        node.create_subscription(TFMessage, "/tf", received["tf"].append, 1000)
    publisher = subprocess.Popen(
        [sys.executable, "-c", RUN_PUBLISHER if publisher_has_tf2 else RUN_PUBLISHER_WITHOUT_TF2,
         "--ros-args", "-p", "duration_s:=2.0", "-p", "marker_rate_hz:=20.0"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 40.0
        while publisher.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        for _ in range(20):  # drain what is still queued
            rclpy.spin_once(node, timeout_sec=0.02)
        output = publisher.stdout.read().decode() if publisher.stdout else ""
        assert publisher.returncode == 0, output
    finally:
        if publisher.poll() is None:
            publisher.kill()
            publisher.wait()
        node.destroy_node()
        rclpy.try_shutdown()

    description = received["description"]
    assert len(description) == 1 and '<robot xmlns:drake="http://drake.mit.edu" name="ur5e"' in description[0].data

    joints = received["joints"]
    # 2 s at 100 Hz from the moment the listener matched; a loaded 2-core box may delay some timer ticks
    assert 120 <= len(joints) <= 215, f"{len(joints)} joint states in 2 s at 100 Hz"
    assert list(joints[0].name) == list(demo_robot.DEMO_JOINT_NAMES)
    stamps_ns = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in joints])
    assert np.all(np.diff(stamps_ns) > 0)
    positions = np.array([m.position for m in joints])
    np.testing.assert_allclose(positions[0], demo_robot.demo_joint_positions(0.0)[0], atol=1e-3)  # starts at rest
    # each sample is the smooth trajectory at its own stamp (the first one starts the motion), however late a
    # timer tick came on a loaded machine
    expected = demo_robot.demo_joint_positions((stamps_ns - stamps_ns[0]) * 1e-9)
    np.testing.assert_allclose(positions, expected, atol=1e-6)

    arrays = received["markers"]
    assert len(arrays) >= 20
    by_type: dict[int, list[Marker]] = {}
    for array in arrays:
        for marker in array.markers:
            by_type.setdefault(marker.type, []).append(marker)
    strips = by_type[Marker.LINE_STRIP]
    lengths = [len(m.points) for m in strips]
    assert lengths == sorted(lengths) and lengths[-1] >= 20, "the tool path grows by one point per message"
    assert by_type[Marker.CUBE] and by_type[Marker.TEXT_VIEW_FACING]
    assert "ur5e" in by_type[Marker.TEXT_VIEW_FACING][0].text

    if TFMessage is None or not publisher_has_tf2:
        assert strips[0].header.frame_id == "base_link", "without TF the markers use the robot's root link"
        assert not received["tf_static"] and not received["tf"]
        if not publisher_has_tf2:
            assert "tf2_msgs is not importable" in output
        return
    assert strips[0].header.frame_id == "world"
    static = {(t.header.frame_id, t.child_frame_id) for m in received["tf_static"] for t in m.transforms}
    assert ("world", "base_link") in static and ("wrist_3_link", "flange") in static
    moving = {(t.header.frame_id, t.child_frame_id) for m in received["tf"] for t in m.transforms}
    assert ("base_link_inertia", "shoulder_link") in moving and len(moving) == 6
    assert abs(len(received["tf"]) - len(joints) / 3) <= 3, "TF at a third of the joint rate"
