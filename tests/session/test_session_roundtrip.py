"""Sessions written by SessionWriter read back with read_session: content, versions, unknown records, truncation."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session import SessionWriter, read_session
from apollo_blender_core.session.format import METADATA_NAME, SESSION_FORMAT
from apollo_blender_core.session.writer import msgdef_for

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
URDF = "<robot name='two'><link name='a'/><link name='b'/></robot>"


def cdr(msg: object, msgtype: str) -> bytes:
    return bytes(STORE.serialize_cdr(msg, msgtype))


def stamp(ns: int) -> object:
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def joint_state(ns: int, names: list[str], pos: list[float]) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=""),
        name=names,
        position=np.array(pos, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )
    return cdr(msg, "sensor_msgs/msg/JointState")


def tf_message(ns: int, parent: str, child: str, x: float, yaw: float) -> bytes:
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)),
        ),
    )
    return cdr(T["tf2_msgs/msg/TFMessage"](transforms=[tr]), "tf2_msgs/msg/TFMessage")


def write_demo(path: Path, *, flush_period_s: float = 1.0) -> None:
    with SessionWriter(path, flush_period_s=flush_period_s) as w:
        rd = w.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        arm = w.add_topic("/arm/joint_states", "sensor_msgs/msg/JointState")
        grip = w.add_topic("/gripper/joint_states", "sensor_msgs/msg/JointState")
        tf = w.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        tf_static = w.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")
        w.write(rd, cdr(T["std_msgs/msg/String"](data=URDF), "std_msgs/msg/String"), 1_000)
        w.write(tf_static, tf_message(0, "odom", "map_marker", 2.0, 0.0), 1_000)
        for i in range(10):
            t = 10_000 + i * 1_000_000
            w.write(arm, joint_state(t, ["j1", "j2"], [i * 1.0, -i * 1.0]), t)
            w.write(tf, tf_message(t, "world", "odom", float(i), 0.0), t)
            if i >= 5:
                w.write(grip, joint_state(t + 500_000, ["finger"], [i * 0.01]), t + 500_000)
        w.add_asset("package://two/meshes/a.stl", b"solid a\nendsolid a\n")
        w.update_info(robot_name="two", missing_meshes=[], future_field={"x": 1})


def test_roundtrip_content(tmp_path: Path) -> None:
    path = tmp_path / "demo.mcap"
    write_demo(path)
    s = read_session(path)
    assert s.kind == "session" and s.is_session
    assert s.robot_description == URDF and s.robot_name == "two"
    assert s.assets == {"package://two/meshes/a.stl": b"solid a\nendsolid a\n"}
    assert s.metadata["format"] == SESSION_FORMAT and s.metadata["version"] == 1
    assert s.metadata["info"]["future_field"] == {"x": 1}
    assert s.metadata["topics"]["/arm/joint_states"]["count"] == 10
    traj = s.joint_states
    assert traj.names == ["j1", "j2", "finger"]
    assert len(traj) == 15
    assert s.start_ns == 1_000 and s.end_ns == 10_000 + 9 * 1_000_000 + 500_000
    # the finger is NaN until first published, then holds its last value between its messages
    first_finger = np.flatnonzero(~np.isnan(traj.column("finger")))[0]
    assert traj.stamps_ns[first_finger] == 10_000 + 5 * 1_000_000 + 500_000
    assert np.isnan(traj.column("finger")[:first_finger]).all()
    row_after = np.flatnonzero(traj.stamps_ns == 10_000 + 6 * 1_000_000)[0]  # an arm row after the finger's
    np.testing.assert_allclose(traj.positions[row_after], [6.0, -6.0, 0.05])
    assert traj.source_topics == ["/arm/joint_states", "/gripper/joint_states"]
    # TF: dynamic world->odom interpolated at log times, static odom->map_marker at any time
    T_world_marker = s.tf.lookup("world", "map_marker", 10_000 + 2_500_000)
    assert T_world_marker is not None
    np.testing.assert_allclose(T_world_marker[:3, 3], [2.5 + 2.0, 0, 0])
    many = s.tf.lookup_many("world", "map_marker", np.array([0, 10_000, 10**12]))
    assert many is not None
    np.testing.assert_allclose(many[:, 0, 3], [2.0, 2.0, 11.0])  # held before the first and after the last
    with pytest.raises(KeyError, match="known joints"):
        traj.column("nope")


def test_newer_version_is_refused_with_upgrade_hint(tmp_path: Path) -> None:
    path = tmp_path / "future.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="apollo_blender 9.0")
        w.add_metadata(METADATA_NAME, {"format": SESSION_FORMAT, "version": "7", "library": "apollo_blender 9.0"})
        w.finish()
    with pytest.raises(SessionError, match=r"format version 7.*reads versions up to 1\. Upgrade apollo_blender"):
        read_session(path)


def test_unknown_records_and_metadata_are_ignored(tmp_path: Path) -> None:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2", library="apollo_blender test")
    # a record of an opcode from the user range (0x80-0xFF): readers must skip it
    buf.write(bytes([0x81]) + (5).to_bytes(8, "little") + b"hello")
    w.add_metadata("someone.else", {"anything": "goes"})
    w.add_metadata(METADATA_NAME, {"format": SESSION_FORMAT, "version": "1", "new_key_from_future": "[1, 2]"})
    schema = w.register_schema("std_msgs/msg/String", "ros2msg", msgdef_for("std_msgs/msg/String").encode())
    channel = w.register_channel("/robot_description", "cdr", schema)
    w.add_message(channel, 5, cdr(T["std_msgs/msg/String"](data=URDF), "std_msgs/msg/String"), 5)
    w.finish()
    path = tmp_path / "unknown.mcap"
    path.write_bytes(buf.getvalue())
    s = read_session(path)
    assert s.robot_description == URDF
    assert s.metadata["new_key_from_future"] == [1, 2]


def test_truncated_session_reads_every_complete_record(tmp_path: Path) -> None:
    path = tmp_path / "big.mcap"
    names = [f"joint_{i}" for i in range(7)]
    with SessionWriter(path) as w:
        cid = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for i in range(3000):
            w.write(cid, joint_state(i * 1_000_000, names, [i * 0.001] * 7), i * 1_000_000)
            if i % 500 == 499:
                w.flush()  # one chunk per 500 messages, as the timed flush would do at 500 Hz
    data = path.read_bytes()
    full = read_session(path)
    assert len(full.joint_states) == 3000
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.75)])  # a crash mid-write: no summary, a torn chunk
    s = read_session(cut)
    # every complete 500-message chunk, and what the torn chunk's LZ4 blocks before the cut hold
    assert 1500 <= len(s.joint_states) < 2500
    np.testing.assert_allclose(s.joint_states.positions, full.joint_states.positions[: len(s.joint_states)])
    assert any("ends early" in p and "session repair" in p for p in s.problems)
    assert read_session(cut).metadata["format"] == SESSION_FORMAT  # the start-of-file metadata survives


def test_metadata_json_round_trips_through_mcap_strings(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    write_demo(path)
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name == METADATA_NAME]
    assert len(records) >= 2  # written at start, on update_info and at close: the last one wins
    assert json.loads(records[-1].metadata["topics"])["/tf"]["count"] == 10
    assert int(records[-1].metadata["end_ns"]) == read_session(path).end_ns


def test_not_a_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match="no such bag or session"):
        read_session(tmp_path / "missing.mcap")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(SessionError, match="is empty"):
        read_session(empty)
    text = tmp_path / "notes.txt"
    text.write_text("hello world")
    with pytest.raises(SessionError, match="is not a bag or session"):
        read_session(text)
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(SessionError, match=r"folder without \.mcap, \.db3 or \.bag"):
        read_session(folder)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_chunk_compressions_and_unchunked(tmp_path: Path, compression: str) -> None:
    from mcap.writer import CompressionType

    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    path = tmp_path / f"{compression}.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=kinds[compression], use_chunking=compression != "none", chunk_size=2000)
        w.start(profile="ros2", library="test")
        schema = w.register_schema("sensor_msgs/msg/JointState", "ros2msg",
                                   msgdef_for("sensor_msgs/msg/JointState").encode())
        channel = w.register_channel("joint_states", "cdr", schema)  # no leading slash, as some tools write
        for i in range(100):
            w.add_message(channel, i, joint_state(i, ["a"], [float(i)]), i)
        w.finish()
    s = read_session(path)
    assert s.kind == "mcap"
    np.testing.assert_array_equal(s.joint_states.column("a"), np.arange(100.0))
    assert list(s.topics) == ["/joint_states"]


def test_robot_description_history_skips_unchanged_repeats(tmp_path: Path) -> None:
    path = tmp_path / "descriptions.mcap"
    other = URDF.replace("'two'", "'three'")
    with SessionWriter(path) as w:
        rd = w.add_topic("/robot_description", "std_msgs/msg/String")
        for stamp, text in [(1, URDF), (2, URDF), (3, other), (4, other), (5, URDF)]:
            w.write(rd, cdr(T["std_msgs/msg/String"](data=text), "std_msgs/msg/String"), stamp)
    s = read_session(path)
    assert [stamp for stamp, _ in s.robot_descriptions] == [1, 3, 5]
    assert s.robot_description == URDF and s.topics["/robot_description"].count == 5


def test_a_corrupt_chunk_in_the_middle_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / "rot.mcap"
    with SessionWriter(path) as w:
        cid = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for i in range(300):
            w.write(cid, joint_state(i, ["a"], [float(i)]), i)
            if i % 100 == 99:
                w.flush()  # three chunks of 100 messages
    data = bytearray(path.read_bytes())
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        second = make_reader(f).get_summary().chunk_indexes[1]
    middle = second.chunk_start_offset + second.chunk_length // 2
    data[middle : middle + 16] = b"\xff" * 16  # bit rot inside the compressed data of the second chunk
    path.write_bytes(bytes(data))
    s = read_session(path)
    np.testing.assert_array_equal(s.joint_states.column("a"), np.r_[0:100, 200:300].astype(float))
    assert any("cannot be read" in p and "skipped" in p for p in s.problems)
