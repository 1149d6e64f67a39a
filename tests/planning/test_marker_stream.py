"""Markers streamed into the planner while reading (session.marker_stream) plan exactly what read_session gives."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from support.ros_messages import S, T, cdr, header, point

from apollo_blender_core.planning.marker_stream import read_session_for_replay
from apollo_blender_core.planning.replay_plan import ReplayOptions, plan_replay
from apollo_blender_core.session import SessionWriter, read_session

T0 = 1_700_000_000 * S








def _marker(t: int, ns: str, marker_id: int, marker_type: int, frame: str, *, action: int = 0,
            points: list[Any] | None = None, lifetime_ns: int = 0, x: float = 0.0) -> Any:
    return T["visualization_msgs/msg/Marker"](
        header=header(t, frame), ns=ns, id=marker_id, type=marker_type, action=action,
        pose=T["geometry_msgs/msg/Pose"](position=point(x, 0, 0.5),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.6, w=0.8)),
        scale=T["geometry_msgs/msg/Vector3"](x=0.05, y=0.05, z=0.05),
        color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.5, b=0.0, a=1.0),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=lifetime_ns // S, nanosec=lifetime_ns % S),
        frame_locked=False, points=points or [], colors=[], texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](header=header(0), format="", data=np.zeros(0, np.uint8)),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False)


def _write(path: Path, *, backwards: bool = False) -> Path:
    """Joint states and TF for 2 s; markers from 0.5 s before them (strips, cubes, a lifetime, DELETE)."""
    with SessionWriter(path) as writer:
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        mk = writer.add_topic("/markers", "visualization_msgs/msg/MarkerArray")
        single = writer.add_topic("/marker", "visualization_msgs/msg/Marker")
        for k in range(101):
            t = T0 + k * S // 50
            writer.write(js, cdr(T["sensor_msgs/msg/JointState"](header=header(t), name=["j"],
                                                                  position=np.array([k / 50.0]),
                                                                  velocity=np.zeros(0), effort=np.zeros(0)),
                                  "sensor_msgs/msg/JointState"), t)
            transform = T["geometry_msgs/msg/TransformStamped"](
                header=header(t, "odom"), child_frame_id="base_link",
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=0.01 * k, y=0.0, z=0.0),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
            writer.write(tf, cdr(T["tf2_msgs/msg/TFMessage"](transforms=[transform]), "tf2_msgs/msg/TFMessage"), t)
        times = [T0 - S // 2 + k * S // 10 for k in range(26)]
        if backwards:
            times[10], times[11] = times[11], times[10]
        for k, t in enumerate(times):
            strip = [point(i * 0.1, 0.01 * (k // 3), 0) for i in range(5)]  # changes every third message
            markers = [_marker(t, "box", k % 3, 1, "base_link", x=0.1 * k, lifetime_ns=S // 20)]
            if k < 15:
                markers.append(_marker(t, "path", 0, 4, "odom", points=strip))
            elif k == 15:
                markers.append(_marker(t, "path", 0, 4, "odom", action=2))
            writer.write(mk, cdr(T["visualization_msgs/msg/MarkerArray"](markers=markers),
                                  "visualization_msgs/msg/MarkerArray"), t)
            writer.write(single, cdr(_marker(t, "dot", 7, 2, "odom", x=0.05 * k), "visualization_msgs/msg/Marker"),
                         t)
    return path


def test_streamed_markers_plan_like_the_full_read(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.mcap")
    full = read_session(path)
    session, stream = read_session_for_replay(path)
    assert stream is not None and session.markers == []
    assert stream.num_events == len(full.markers)
    assert (session.start_ns, session.end_ns) == (full.start_ns, full.end_ns)
    assert session.start_ns == T0 - S // 2  # the marker topics start first
    for name, info in full.topics.items():
        assert (session.topics[name].first_ns, session.topics[name].last_ns, session.topics[name].count) == (
            info.first_ns, info.last_ns, info.count)
    np.testing.assert_array_equal(session.joint_states.stamps_ns, full.joint_states.stamps_ns)

    options = ReplayOptions(fps=20)
    expected = plan_replay(full, None, options)
    planned = plan_replay(session, None, options, markers=stream)
    assert planned.fixed_frame == expected.fixed_frame == "odom"
    assert [(t.topic, t.collection_name, t.kind) for t in planned.markers.tracks] == [
        (t.topic, t.collection_name, t.kind) for t in expected.markers.tracks]
    assert len(planned.markers.tracks) == 5
    for got, want in zip(planned.markers.tracks, expected.markers.tracks, strict=True):
        np.testing.assert_array_equal(got.geometry_index, want.geometry_index)
        np.testing.assert_allclose(got.T_fixed_marker, want.T_fixed_marker, atol=1e-12)
        np.testing.assert_array_equal(got.scale, want.scale)
        np.testing.assert_array_equal(got.color, want.color)
        assert len(got.geometries) == len(want.geometries)
        for g_got, g_want in zip(got.geometries, want.geometries, strict=True):
            np.testing.assert_array_equal(g_got.points, g_want.points)
    path_track = planned.markers.track("path", 0)
    assert len(path_track.geometries) == 5  # 15 messages before the DELETE, the strip changes every third one
    assert not path_track.alive[-1]  # deleted at k = 15


def test_a_topic_going_back_in_time_is_put_in_order_by_the_planner(tmp_path: Path) -> None:
    path = _write(tmp_path / "back.mcap", backwards=True)
    full = read_session(path)
    session, stream = read_session_for_replay(path)
    assert stream.out_of_order and session.markers == []
    options = ReplayOptions(fps=20)
    expected = plan_replay(full, None, options)  # plans the full read's markers sorted by log time
    planned = plan_replay(session, None, options, markers=stream)
    assert [(t.collection_name, t.kind) for t in planned.markers.tracks] == [
        (t.collection_name, t.kind) for t in expected.markers.tracks]
    for got, want in zip(planned.markers.tracks, expected.markers.tracks, strict=True):
        np.testing.assert_array_equal(got.alive, want.alive)
        np.testing.assert_allclose(got.T_fixed_marker, want.T_fixed_marker, atol=1e-12)


def test_joint_state_and_tf_runs_are_read_while_markers_stream(tmp_path: Path) -> None:
    """Back-to-back JointState and TF messages come from the bag in runs: the replay read decodes them as
    read_session does, and the markers between them still go to the planner."""
    path = tmp_path / "runs.mcap"
    with SessionWriter(path) as writer:
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        mk = writer.add_topic("/marker", "visualization_msgs/msg/Marker")
        for k in range(600):
            t = T0 + k * S // 1000
            topic, message = (js, cdr(T["sensor_msgs/msg/JointState"](
                header=header(t), name=["a", "b"], position=np.array([k / 600.0, -k / 600.0]),
                velocity=np.zeros(0), effort=np.zeros(0)), "sensor_msgs/msg/JointState")) if k < 300 else (
                tf, cdr(T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
                    header=header(t, "odom"), child_frame_id="base_link",
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=0.001 * k, y=0.0, z=0.0),
                        rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))]),
                    "tf2_msgs/msg/TFMessage"))
            writer.write(topic, message, t)
            if k % 100 == 50:
                writer.write(mk, cdr(_marker(t, "dot", k, 2, "odom"), "visualization_msgs/msg/Marker"), t)
    full = read_session(path)
    session, stream = read_session_for_replay(path)
    assert len(full.joint_states) == len(session.joint_states) == 300 and len(full.markers) == 6
    np.testing.assert_array_equal(session.joint_states.positions, full.joint_states.positions)
    np.testing.assert_array_equal(session.joint_states.stamps_ns, full.joint_states.stamps_ns)
    assert session.tf.lookup("odom", "base_link", T0 + 450 * S // 1000) is not None
    np.testing.assert_allclose(session.tf.lookup("odom", "base_link", T0 + 450 * S // 1000),
                               full.tf.lookup("odom", "base_link", T0 + 450 * S // 1000))
    assert stream.num_events == 6 and session.markers == []
    assert (session.start_ns, session.end_ns) == (full.start_ns, full.end_ns) == (T0, T0 + 599 * S // 1000)
