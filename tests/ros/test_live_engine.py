"""The live engine in this process with real rclpy and a real Blender scene, fed by a publisher process on the
isolated loopback domain: the view shows the newest joint state (FK exact, no backlog at 1 kHz), follows TF,
draws the markers, and picks up a description published late; markers of every type, a point cloud and a laser
scan look exactly as in the replay of the session recorded meanwhile. Every wait is for an event, with a
timeout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from apollo_blender_core.live.mirror import LiveFrame  # noqa: E402
from apollo_blender_ros.live.engine import LiveEngine, LiveSettings  # noqa: E402
from apollo_blender_ros.testing.live_traffic import base_x, joint_positions, write_robot  # noqa: E402
from apollo_blender_ros.testing.synthetic_traffic import UR5_JOINTS  # noqa: E402

PY = sys.executable
TIMEOUT_S = 120.0


def make_live_robot(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The test arm, its package, and a URDD cache, one per test run for every live test module (the first
    build is the slow one)."""
    folder = tmp_path_factory.getbasetemp() / "live_robot"
    urdf = folder / "live_test_description" / "urdf" / "live_arm.urdf"
    package_dir = urdf.parents[1]
    if not urdf.is_file():
        urdf, _, package_dir = write_robot(folder)
    return {"urdf": urdf, "package": package_dir.name, "package_dir": package_dir, "cache": folder / "cache"}


@pytest.fixture(scope="module")
def live_robot(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return make_live_robot(tmp_path_factory)


class Traffic:
    """The publisher process (apollo_blender_ros.testing.live_traffic) with its log and go file."""

    def __init__(self, tmp_path: Path, env: dict[str, str], *args: str) -> None:
        self.log, self.go = tmp_path / "traffic.log", tmp_path / "traffic.go"
        self._out = self.log.open("wb")
        self.process = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.live_traffic", "--go-file", str(self.go),
                                         "--match-timeout", str(TIMEOUT_S), *args],
                                        env=env, stdout=self._out, stderr=subprocess.STDOUT)

    def report(self) -> dict[str, Any] | None:
        for line in reversed(self.log.read_text().splitlines()):
            if line.startswith('{"sent"'):
                found: dict[str, Any] = json.loads(line)
                return found
            if line.startswith('{"error"'):
                raise AssertionError(line)
        if self.process.poll() not in (None, 0):
            raise AssertionError(f"the publisher failed:\n{self.log.read_text()[-3000:]}")
        return None

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(30)
        self._out.close()


def traffic_env(ros_env: dict[str, str], live_robot: dict[str, Any]) -> dict[str, str]:
    return {**ros_env, "APOLLO_BLENDER_CACHE": str(live_robot["cache"])}


def step_until(engine: LiveEngine, done: Callable[[LiveFrame], bool], what: str, *, view: Any = None,
               each: Callable[[LiveFrame], None] | None = None, timeout_s: float = TIMEOUT_S) -> LiveFrame:
    """Step at ~60 Hz (applying to ``view``) until ``done(frame)``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frame = engine.step()
        if view is not None:
            view.apply(frame)
        if each is not None:
            each(frame)
        if done(frame):
            return frame
        time.sleep(1 / 60)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def matched(engine: LiveEngine, topics: set[str]) -> bool:
    return topics <= {t.topic for t in engine.topics() if t.publishers >= 1}


@pytest.fixture
def engine(live_robot: dict[str, Any]) -> Iterator[LiveEngine]:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    engine = LiveEngine(LiveSettings(package_paths={live_robot["package"]: live_robot["package_dir"]},
                                     cache_root=live_robot["cache"] / "urdd"), log=lambda line: None)
    engine.connect()
    yield engine
    engine.close()


def expected_q(robot: Any, index: int) -> np.ndarray:
    values = dict(zip(UR5_JOINTS, joint_positions(index, len(UR5_JOINTS)), strict=True))
    return np.array([values[str(name)] for name in robot.dof_names])


def test_the_view_shows_fk_of_the_newest_joint_state_tf_and_markers(
        tmp_path: Path, ros_env: dict[str, str], live_robot: dict[str, Any], engine: LiveEngine) -> None:
    from apollo_blender_core.blender.live import LiveView

    traffic = Traffic(tmp_path, traffic_env(ros_env, live_robot), "--description", str(live_robot["urdf"]),
                      "--duration", "3", "--joint-rate", "1000", "--tf-rate", "50", "--marker-array-rate", "30")
    view = LiveView()
    steps: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def keep(frame: LiveFrame) -> None:
        if frame.robot is not None and frame.joint_messages:
            links = np.array([np.array(obj.matrix_world) for obj in view.robot.link_objects])
            steps.append((frame.joint_messages, frame.q.copy(), frame.T_fixed_root.copy(), links))

    topics = {"/robot_description", "/joint_states", "/tf", "/visualization_marker_array"}
    try:
        step_until(engine, lambda f: f.robot is not None and matched(engine, topics), "the robot and the publishers",
                   view=view)
        traffic.go.touch()
        report: list[dict[str, Any]] = []

        def all_in(frame: LiveFrame) -> bool:
            if not report and (found := traffic.report()) is not None:
                report.append(found)
            return bool(report) and frame.joint_messages == report[0]["sent"]["/joint_states"]

        last = step_until(engine, all_in, "every joint state", view=view, each=keep)
    finally:
        traffic.close()
    sent = report[0]["sent"]
    robot = view.robot.robot
    assert len(steps) > 20, "the view was stepped too rarely to say anything"
    for count, q, T_root, links in steps:
        # latest wins, no backlog: the view shows message number `count`, the newest one received
        assert np.array_equal(q, expected_q(robot, count - 1))
        expected = T_root @ robot.fk(q)
        assert np.abs(links - expected).max() < 1e-5
    assert len({count for count, *_ in steps}) > 10  # the pose moved with the stream
    assert last.T_fixed_root[0, 3] == pytest.approx(base_x(sent["/tf"] - 1))  # the base follows TF
    assert np.allclose(np.array(view.robot.root_object.matrix_world), last.T_fixed_root, atol=1e-6)
    assert len(last.markers) == 20 and all(view.marker_object(key) is not None for key in last.markers)
    assert engine.status().latency_ms is not None


def test_a_description_published_late_is_picked_up(
        tmp_path: Path, ros_env: dict[str, str], live_robot: dict[str, Any], engine: LiveEngine) -> None:
    from apollo_blender_core.blender.live import LiveView

    traffic = Traffic(tmp_path, traffic_env(ros_env, live_robot), "--description", str(live_robot["urdf"]),
                      "--description-after", "1.0", "--duration", "2.5", "--joint-rate", "200")
    view = LiveView()
    seen: list[tuple[bool, int]] = []
    try:
        step_until(engine, lambda f: matched(engine, {"/joint_states", "/robot_description"}), "the publishers")
        traffic.go.touch()
        frame = step_until(engine, lambda f: traffic.report() is not None and f.robot is not None, "the robot",
                           view=view, each=lambda f: seen.append((f.robot is not None, f.joint_messages)))
        frame = step_until(engine, lambda f: f.joint_messages == traffic.report()["sent"]["/joint_states"],  # type: ignore[index]
                           "every joint state", view=view)
    finally:
        traffic.close()
    assert any(not has_robot and count > 0 for has_robot, count in seen), "the robot was there before it was sent"
    assert frame.robot_version == 1 and view.robot is not None and view.robot.robot.name == "live_arm"
    assert np.array_equal(frame.q, expected_q(view.robot.robot, frame.joint_messages - 1))
    assert np.array_equal(view.robot.state, frame.q)


def test_marker_actions_follow_rviz() -> None:
    from geometry_msgs.msg import Point
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    from apollo_blender_core.live.marker_mirror import MarkerMirror

    def marker(ns: str, ident: int, action: int = Marker.ADD, kind: int = Marker.LINE_STRIP) -> Marker:
        m = Marker(ns=ns, id=ident, type=kind, action=action)
        m.header.frame_id = "map"
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.2
        m.color.a = 1.0
        m.points = [Point(x=float(k), y=0.0, z=0.0) for k in range(3)]
        return m

    def array(*markers: Marker) -> bytes:
        return bytes(serialize_message(MarkerArray(markers=list(markers))))

    T_map = np.eye(4)
    T_map[2, 3] = 1.0
    mirror = MarkerMirror()

    def feed(data: bytes, now_ns: int = 0) -> None:
        mirror.feed("/m", [data], is_array=True, now_ns=now_ns, lookup=lambda t, s: T_map, fixed_frame="world")

    feed(array(marker("a", 1), marker("a", 2), marker("b", 1, kind=Marker.CUBE)))
    assert sorted(mirror.markers) == [("/m", "a", 1), ("/m", "a", 2), ("/m", "b", 1)]
    cube = mirror.markers[("/m", "b", 1)]
    assert cube.kind == "cubes" and np.allclose(cube.scale, 0.2) and np.allclose(cube.matrix[:3, :3], np.eye(3))
    assert cube.matrix[2, 3] == 1.0
    assert mirror.markers[("/m", "a", 1)].geometry.edges.shape == (2, 2)
    changed, removed = mirror.take_changes()
    assert len(changed) == 3 and removed == []
    feed(array(marker("a", 2, Marker.DELETE)))
    feed(array(marker("a", 0, Marker.DELETEALL)))
    assert sorted(mirror.markers) == [("/m", "b", 1)]
    assert mirror.take_changes() == ([], [("/m", "a", 1), ("/m", "a", 2)])
    short = marker("c", 1)
    short.lifetime.nanosec = 500
    feed(array(short), now_ns=1000)
    mirror.update(1499, lambda t, s: T_map, "world")
    assert ("/m", "c", 1) in mirror.markers
    mirror.update(1500, lambda t, s: T_map, "world")
    assert ("/m", "c", 1) not in mirror.markers


def test_the_command_imports_without_rclpy() -> None:
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "from apollo_blender_core.cli import main\n"
            "print(main(['live', '--duration', '1']))")
    result = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("1")
    assert "error: live needs ROS 2's rclpy" in result.stderr and "Traceback" not in result.stderr


def world_points(obj: Any) -> np.ndarray:
    """(n, 3) the evaluated object's vertices (mesh) or points (point cloud) in world space, in their order."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    M = np.array(evaluated.matrix_world)
    parts = []
    if obj.type == "MESH":
        geometry = evaluated.evaluated_geometry()
        if geometry.mesh is not None:
            parts.append((geometry.mesh.vertices, "co"))
        if geometry.pointcloud is not None:
            parts.append((geometry.pointcloud.attributes["position"].data, "vector"))
    else:
        parts.append((evaluated.to_mesh().vertices, "co"))
    found = []
    for data, name in parts:
        values = np.empty(3 * len(data), np.float32)
        data.foreach_get(name, values)
        found.append(values.reshape(-1, 3).astype(np.float64))
    if obj.type != "MESH":
        evaluated.to_mesh_clear()
    local = np.concatenate(found) if found else np.zeros((0, 3))
    world: np.ndarray = local @ M[:3, :3].T + M[:3, 3]
    return world


def test_markers_and_displays_look_as_in_the_replay_of_their_recording(
        tmp_path: Path, ros_env: dict[str, str], live_robot: dict[str, Any]) -> None:
    from apollo_blender_core.blender.live import LiveView
    from apollo_blender_core.planning.markers import TYPE_NAMES
    from apollo_blender_core.planning.replay_plan import ReplayOptions
    from apollo_blender_core.replay import replay_to_scene
    from apollo_blender_ros.testing.live_traffic import SHOWCASE_MARKERS, SHOWCASE_POINTS, SHOWCASE_SCAN

    bpy.ops.wm.read_factory_settings(use_empty=True)
    topics = (SHOWCASE_MARKERS, SHOWCASE_POINTS, SHOWCASE_SCAN)
    engine = LiveEngine(LiveSettings(topics=topics, fixed_frame="map"), log=lambda line: None)
    mesh = live_robot["package_dir"] / "meshes" / "tool.stl"
    traffic = Traffic(tmp_path, traffic_env(ros_env, live_robot), "--duration", "1.5", "--joint-rate", "0",
                      "--showcase-rate", "10", "--showcase-mesh", f"file://{mesh}")
    engine.connect()
    view = LiveView()
    try:
        step_until(engine, lambda f: matched(engine, set(topics)), "the showcase publishers")
        session = engine.start_recording(tmp_path / "showcase.mcap")
        traffic.go.touch()

        def all_in(frame: LiveFrame) -> bool:
            report = traffic.report()
            received = {t.topic: t.received for t in engine.topics()}
            return report is not None and all(received[t] == report["sent"][t] for t in topics)

        frame = step_until(engine, all_in, "every showcase message", view=view)
        engine.stop_recording()
    finally:
        traffic.close()
        engine.close()
    assert {int(m.type) for m in frame.markers.values()} == set(TYPE_NAMES)
    assert sorted(frame.displays) == sorted(topics[1:])
    live: dict[str, np.ndarray] = {}
    for key in frame.markers:
        obj = view.marker_object(key)
        assert obj is not None and not obj.hide_viewport, key
        live[f"marker {TYPE_NAMES[key[2]]}"] = world_points(obj)
        live[f"color {TYPE_NAMES[key[2]]}"] = np.array(obj.color)
    assert view.marker_object((SHOWCASE_MARKERS, "showcase", 9)).data.body == "live 4"
    for topic in topics[1:]:
        (obj,) = view.display_objects(topic)
        live[f"display {topic}"] = world_points(obj)

    result = replay_to_scene(session, ReplayOptions(fixed_frame="map"), camera="none", look="none")
    scene = result.scene
    scene.frame_set(scene.frame_end)
    for ident, name in TYPE_NAMES.items():
        shown = [o for o in bpy.data.collections[f"markers/showcase/{ident}"].objects if not o.hide_viewport]
        assert len(shown) == 1, (name, shown)
        replayed = world_points(shown[0])
        assert replayed.shape == live[f"marker {name}"].shape and len(replayed) > 0, name
        assert np.abs(replayed - live[f"marker {name}"]).max() < 1e-5, name
        assert np.allclose(np.array(shown[0].color), live[f"color {name}"], atol=1e-6), name
    for topic in topics[1:]:
        (obj,) = result.built.display_collections[topic].objects
        replayed = world_points(obj)
        assert replayed.shape == live[f"display {topic}"].shape and len(replayed) > 50, topic
        assert np.abs(replayed - live[f"display {topic}"]).max() < 1e-5, topic


def test_a_best_effort_publisher_appearing_later_is_resubscribed_as_the_recorder_does() -> None:
    """The engine discovers and resubscribes through the recorder's code (apollo_blender_ros.subscriptions): a
    best-effort publisher appearing beside a reliable one gets the topic resubscribed, and both are heard."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    lines: list[str] = []
    engine = LiveEngine(LiveSettings(topics=["/joint_states"], discovery_period_s=0.1), log=lines.append)
    engine.connect()
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("live_resubscribe_test", context=context)
    try:
        reliable = node.create_publisher(JointState, "/joint_states", QoSProfile(depth=100))
        step_until(engine, lambda f: "live: /joint_states: 1 publisher matched" in lines, "the reliable match")
        assert any("mirroring /joint_states" in line and "qos reliable/volatile" in line for line in lines), lines
        best_effort = node.create_publisher(
            JointState, "/joint_states", QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        step_until(engine, lambda f: any("resubscribed as best_effort/volatile" in line for line in lines)
                   and "live: /joint_states: 2 publishers matched" in lines, "the resubscription")
        step_until(engine, lambda f: reliable.get_subscription_count() >= 1
                   and best_effort.get_subscription_count() >= 1, "both publishers to match")
        reliable.publish(JointState(name=["a"], position=[1.0]))
        best_effort.publish(JointState(name=["b"], position=[2.0]))
        step_until(engine, lambda f: engine.mirror.joints.values == {"a": 1.0, "b": 2.0}, "both joint states")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        engine.close()
