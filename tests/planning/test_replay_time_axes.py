"""Replay time axes: the span comes from the topics that move something; spans too long for memory, odd joint
values and odd markers give a scene or a clear error, never a traceback."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.ros_messages import S, T, cdr, joint_state, marker, marker_array, tf_message

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.replay_plan import MAX_FRAMES, ReplayOptions, frame_stamps, plan_replay
from apollo_blender_core.session import SessionWriter, read_session
from apollo_blender_core.urdd.robots import load_robot

WALL = 1_765_000_000 * S  # a wall-clock log time
ARM_URDF = """<robot name="arm">
  <link name="base_link"/><link name="upper"/>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""


def write_session(path: Path, *, joints: Sequence[tuple[int, list[str], list[float]]] = (),
                  tf_times: Sequence[int] = (), markers: Sequence[tuple[int, bytes]] = (),
                  description_ns: int | None = None) -> Path:
    """A session with an optional latched description, the given joint states, /tf samples and marker arrays."""
    with SessionWriter(path) as writer:
        if description_ns is not None:
            rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
            writer.write(rd, cdr(T["std_msgs/msg/String"](data=ARM_URDF), "std_msgs/msg/String"), description_ns)
        if joints:
            js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
            for t, names, positions in joints:
                writer.write(js, joint_state(t, names, positions), t)
        if tf_times:
            tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
            for t in tf_times:
                writer.write(tf, tf_message(t, "odom", "base_link", (0.1, 0, 0)), t)
        if markers:
            mk = writer.add_topic("/markers", "visualization_msgs/msg/MarkerArray")
            for t, data in markers:
                writer.write(mk, data, t)
    return path


def ramp(start_ns: int, seconds: float = 2.0, hz: int = 10) -> list[tuple[int, list[str], list[float]]]:
    return [(start_ns + k * S // hz, ["shoulder"], [k / hz]) for k in range(int(seconds * hz) + 1)]


@pytest.fixture(scope="module")
def arm() -> Any:
    return load_robot(ARM_URDF)


def test_a_latched_description_stamped_near_zero_does_not_stretch_the_replay(tmp_path: Path, arm: Any) -> None:
    session = read_session(write_session(tmp_path / "s.mcap", joints=ramp(WALL), description_ns=S))
    assert session.start_ns == S  # the session itself spans ~56 years
    plan = plan_replay(session, arm, ReplayOptions(fps=10))
    assert plan.num_frames == 21 and int(plan.stamps_ns[0]) == WALL
    np.testing.assert_allclose(plan.robots[0].q[:, 0], np.arange(21) / 10, atol=1e-9)


def test_mixed_clocks_are_refused_before_allocating_naming_the_topics(tmp_path: Path, arm: Any) -> None:
    sim = [5 * S + k * S // 10 for k in range(21)]  # /tf on sim time, the joint states on the wall clock
    session = read_session(write_session(tmp_path / "s.mcap", joints=ramp(WALL), tf_times=sim, description_ns=0))
    with pytest.raises(ReplayError) as error:
        plan_replay(session, arm, ReplayOptions(fps=30))
    message = str(error.value)
    assert f"more than the {MAX_FRAMES:,} frames" in message
    assert "/joint_states 1764999995.000..1764999997.000 s" in message and "/tf 0.000..2.000 s" in message
    assert "--start/--end" in message and "--speed/--fps" in message
    # the advice works: a window on the joint states (seconds from the first moving message) replays
    offset_s = (WALL - 5 * S) / S
    plan = plan_replay(session, arm, ReplayOptions(fps=10, start_s=offset_s, end_s=offset_s + 2))
    assert plan.num_frames == 21 and int(plan.stamps_ns[0]) == WALL


def test_frame_stamps_refuses_a_window_of_too_many_frames() -> None:
    with pytest.raises(ReplayError, match="more than 2,000,000"):
        frame_stamps(0, 10**7 * S, 30.0)
    assert frame_stamps(0, S, 30.0).size == 31


def test_non_finite_joint_values_are_dropped_with_a_warning(tmp_path: Path, arm: Any) -> None:
    samples = ramp(WALL)
    samples[5] = (samples[5][0], ["shoulder"], [float("nan")])
    samples[6] = (samples[6][0], ["shoulder"], [float("inf")])
    plan = plan_replay(read_session(write_session(tmp_path / "s.mcap", joints=samples)), arm, ReplayOptions(fps=10))
    q = plan.robots[0].q[:, 0]
    assert np.isfinite(q).all() and (np.diff(q) >= -1e-12).all()
    np.testing.assert_allclose(q[[4, 7, 20]], [0.4, 0.7, 2.0], atol=1e-9)  # the samples around are kept
    assert any("non-finite" in p for p in plan.problems), plan.problems


def test_joint_names_that_match_no_joint_leave_the_robot_at_zero(tmp_path: Path, arm: Any) -> None:
    samples = [(t, ["elbow", "wrist"], [1.0, 2.0]) for t, _, _ in ramp(WALL)]
    plan = plan_replay(read_session(write_session(tmp_path / "s.mcap", joints=samples)), arm, ReplayOptions(fps=10))
    assert plan.num_frames == 21 and not plan.robots[0].q.any()
    assert any("match no joint" in p and "elbow" in p for p in plan.problems)


def test_stamps_that_go_backwards_are_put_in_order(tmp_path: Path, arm: Any) -> None:
    samples = ramp(WALL)
    shuffled = samples[10:] + samples[:10]  # the file's log times jump back by a second halfway
    plan = plan_replay(read_session(write_session(tmp_path / "s.mcap", joints=shuffled)), arm, ReplayOptions(fps=10))
    assert plan.num_frames == 21 and int(plan.stamps_ns[0]) == WALL
    np.testing.assert_allclose(plan.robots[0].q[:, 0], np.arange(21) / 10, atol=1e-9)


def _points_marker_cdr(t: int, points: np.ndarray) -> bytes:
    """A MarkerArray with one POINTS marker of ``points (n, 3)``: one point serialised, then the rest spliced in
    (a Point is 24 bytes, so every later field keeps its alignment)."""
    sentinel = (1.25e300, -3.5e299, 7.75e298)
    data = marker_array([marker(t, "odom", marker_type=8, points=[sentinel])])
    at = data.index(np.array(sentinel, "<f8").tobytes())
    count_at = at - 4 if int.from_bytes(data[at - 4:at], "little") == 1 else at - 8  # the uint32 point count
    assert int.from_bytes(data[count_at:count_at + 4], "little") == 1
    body = np.ascontiguousarray(points, "<f8").tobytes()
    return (data[:count_at] + len(points).to_bytes(4, "little") + data[count_at + 4:at] + body
            + data[at + 24:])


def test_a_marker_with_a_million_points_is_thinned(tmp_path: Path) -> None:
    n = 1_000_000
    points = np.random.default_rng(0).uniform(-1, 1, (n, 3))
    big = _points_marker_cdr(WALL, points)
    session = read_session(write_session(tmp_path / "s.mcap", markers=[(WALL, big), (WALL + S, big)]))
    plan = plan_replay(session, None, ReplayOptions(fps=10, max_marker_points=50_000))
    (track,) = plan.markers.tracks
    assert plan.num_frames == 11 and len(track.geometries.points) == 50_000
    np.testing.assert_allclose(track.geometries.points[:3], points[:60:20], atol=1e-6)  # every 20th point
    assert any("drawing every 20th point" in p for p in plan.problems), plan.problems


def test_an_unknown_marker_type_is_skipped_with_a_warning(tmp_path: Path) -> None:
    data = marker_array([marker(WALL, "odom", marker_type=99, marker_id=1), marker(WALL, "odom", marker_id=2)])
    session = read_session(write_session(tmp_path / "s.mcap", markers=[(WALL, data), (WALL + S, data)]))
    plan = plan_replay(session, None, ReplayOptions(fps=10))
    assert [track.marker_id for track in plan.markers.tracks] == [2]
    assert any("unknown marker type 99" in p for p in plan.problems)


@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="apollo-blender replay needs Blender's bpy")
def test_the_cli_prints_the_span_error_and_exits_1(tmp_path: Path) -> None:
    sim = [5 * S + k * S // 10 for k in range(21)]
    path = write_session(tmp_path / "s.mcap", joints=ramp(WALL), tf_times=sim, description_ns=0)
    run = subprocess.run([sys.executable, "-m", "apollo_blender_core.cli", "replay", str(path), "--quiet",
                          "-o", str(tmp_path / "s.blend")], capture_output=True, text=True, timeout=300,
                         stdin=subprocess.DEVNULL)
    assert run.returncode == 1, run.stdout + run.stderr
    (error,) = [line for line in run.stderr.splitlines() if line.startswith("error: ")]
    assert error.startswith("error: replaying") and "/joint_states" in error and "--start/--end" in error
    assert "Traceback" not in run.stderr and not (tmp_path / "s.blend").exists()
