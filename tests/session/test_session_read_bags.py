"""read_session on the real bags in ../shared/data/bags: every format and quirk, real counts."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Reader as Rosbag1Reader
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session import read_session


def test_ros1_pr2_joint_states_old_header_and_topic_without_slash() -> None:
    bag = shared_data("bags", "ros1", "pr2_joint_states", "joint_states_indexed.bag")
    session = read_session(bag)
    traj = session.joint_states
    assert session.kind == "rosbag1"
    assert len(traj) == 1598
    assert len(traj.names) == 42
    assert session.topics["/joint_states"].count == 1598
    assert any("'joint_states' read as '/joint_states'" in p for p in session.problems)
    assert np.all(np.diff(traj.stamps_ns) >= 0)
    # compare against rosbags' own ROS 1 decoding of the same bag
    store = get_typestore(Stores.ROS1_NOETIC)
    with Rosbag1Reader(bag) as reader:
        decoded = [(t, store.deserialize_ros1(d, c.msgtype)) for c, t, d in reader.messages()]
    for k in (0, 700, 1597):
        stamp, msg = decoded[k]
        row = traj.positions[k]
        assert traj.stamps_ns[k] == stamp
        got = [row[traj.names.index(n)] for n in msg.name]
        np.testing.assert_allclose(got, msg.position)
        assert traj.header_stamps_ns[k] == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    assert not np.isnan(traj.positions).any()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_derived_ros2_pr2_bags_have_description_and_same_joint_states(storage: str) -> None:
    bag = shared_data("bags", "derived", f"pr2_joint_states_{storage}")
    session = read_session(bag)
    assert session.kind == "rosbag2"
    assert len(session.joint_states) == 1598
    assert len(session.joint_states.names) == 42
    assert session.robot_description is not None and session.robot_description.lstrip().startswith("<")
    assert session.robot_name == "pr2"
    assert len(session.robot_descriptions) == 1
    assert session.topics["/robot_description"].count == 1


def test_ros1_and_ros2_pr2_agree() -> None:
    ros1 = read_session(shared_data("bags", "ros1", "pr2_joint_states", "joint_states_indexed.bag"))
    ros2 = read_session(shared_data("bags", "derived", "pr2_joint_states_mcap"))
    assert ros1.joint_states.names == ros2.joint_states.names
    np.testing.assert_allclose(ros1.joint_states.positions, ros2.joint_states.positions)


@pytest.mark.parametrize("name", ["example.bag", "example-bz2.bag", "example-lz4.bag"])
def test_ros1_turtlesim_tf_plain_bz2_lz4(name: str) -> None:
    session = read_session(shared_data("bags", "ros1", "turtlesim_tf", name))
    assert sum(t.count for t in session.topics.values()) == 8647
    assert session.topics["/tf"].count == 2688  # two connections of legacy tf/tfMessage on one topic
    assert session.topics["/tf"].type == "tf2_msgs/msg/TFMessage"
    assert set(session.tf.frames) == {"world", "turtle1", "turtle2", "carrot"}
    assert session.tf.roots() == ["world"]
    assert session.tf.is_static("carrot") and not session.tf.is_static("turtle1")
    mid = (session.start_ns + session.end_ns) // 2
    T = session.tf.lookup("world", "carrot", mid)
    assert T is not None
    T_world_turtle1 = session.tf.lookup("world", "turtle1", mid)
    T_turtle1_carrot = session.tf.lookup("turtle1", "carrot", mid)
    assert T_world_turtle1 is not None and T_turtle1_carrot is not None
    np.testing.assert_allclose(T, T_world_turtle1 @ T_turtle1_carrot, atol=1e-12)
    assert session.tf.lookup("world", "nowhere", mid) is None


def test_ros1_empty_bag_gives_empty_session() -> None:
    session = read_session(shared_data("bags", "ros1", "turtlesim_tf", "no-messages.bag"))
    assert len(session.joint_states) == 0
    assert session.markers == [] and session.topics == {}
    assert session.start_ns == session.end_ns == 0


def test_ros1_broken_definition_fails_clearly() -> None:
    bag = shared_data("bags", "ros1", "markers", "bag-with-empty-message-definition.bag")
    message = r"broken: topic '/led_array_status' \(led_array_msgs/msg/Status\) has an empty message definition"
    with pytest.raises(SessionError, match=message):
        read_session(bag)


@pytest.mark.parametrize("name", ["only-a-cube.bag", "only-a-cube-no-tf-ros-melodic.bag"])
def test_ros1_cube_marker(name: str) -> None:
    session = read_session(shared_data("bags", "ros1", "markers", name))
    assert len(session.markers) == 1
    event = session.markers[0]
    m = event.marker
    assert event.topic == "/marker_in_parent_frame"
    assert m.type == 1 and m.frame_id == "parent_frame"
    np.testing.assert_allclose(m.color, [0, 0, 1, 0.5])
    np.testing.assert_allclose(m.scale, [1, 1, 1])
    if name == "only-a-cube.bag":
        assert session.tf.parent("child_frame") == "parent_frame"


def test_ros1_sparse_calibration_joint_states_keep_large_wheel_angles() -> None:
    session = read_session(shared_data("bags", "ros1", "ubr1_calibration_joint_states", "calibration_poses.bag"))
    traj = session.joint_states
    assert len(traj) == 61
    assert np.nanmin(traj.positions) < -700  # continuous wheel joints near -800 rad, not wrapped


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_talker_qos_mismatch_still_reads_every_message(storage: str) -> None:
    bag = shared_data("bags", "ros2", "rosbag2_talker", storage, "talker")
    with AnyReader([bag]) as reader:  # the quirk: rosbags lists 20 messages and iterates none
        assert sum(1 for _ in reader.messages()) == 0
    session = read_session(bag)
    assert session.topics["/topic"].count == 10
    assert session.topics["/rosout"].count == 10


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_split_bag(storage: str) -> None:
    session = read_session(shared_data("bags", "ros2", "rosbag2_split", storage, "wbag"))
    assert sum(t.count for t in session.topics.values()) == 6074
    assert session.topics["/AAA"].count == 804


def test_ros2_empty_bag_with_wal_files() -> None:
    session = read_session(shared_data("bags", "ros2", "rosbag2_empty", "sqlite3", "empty_bag"))
    assert sum(t.count for t in session.topics.values()) == 0
    assert session.start_ns == 0 and len(session.joint_states) == 0


def test_ros2_raw_mcap_without_metadata_yaml() -> None:
    session = read_session(shared_data("bags", "ros2", "rosbag2_raw_mcap", "only_topics.mcap"))
    assert session.kind == "mcap"
    assert session.topics["/parameter_events"].count == 7


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_ros2_alltypes_joint_states_and_tf(storage: str) -> None:
    bag = shared_data("bags", "ros2", "rosbags_rs_alltypes", f"test_bag_{storage}")
    session = read_session(bag)
    assert sum(t.count for t in session.topics.values()) == 188
    with AnyReader([bag]) as reader:
        conn = next(c for c in reader.connections if c.msgtype == "sensor_msgs/msg/JointState")
        msgs = [reader.deserialize(d, conn.msgtype) for _, _, d in reader.messages([conn])]
    traj = session.joint_states
    assert len(traj) == len(msgs)
    for row, msg in zip(traj.positions, msgs, strict=True):
        np.testing.assert_allclose([row[traj.names.index(n)] for n in msg.name], msg.position)


def test_custom_types_bag_reads() -> None:
    session = read_session(shared_data("bags", "ros2", "rosbag2_cdr_test", "mcap", "cdr_test"))
    assert session.topics["/array_topic"].count == 4
    assert session.topics["/test_topic"].type == "test_msgs/msg/BasicTypes"


def test_rosbag2_folder_without_metadata_yaml_reads(tmp_path: Path) -> None:
    """A recorder SIGKILLed before writing metadata.yaml leaves intact storage files."""
    src = shared_data("bags", "derived", "pr2_joint_states_mcap")
    folder = tmp_path / "killed"
    folder.mkdir()
    for f in src.iterdir():
        if f.name != "metadata.yaml":
            shutil.copy(f, folder / f.name)
    with pytest.raises(Exception, match="metadata"), AnyReader([folder]):
        pass
    session = read_session(folder)
    assert len(session.joint_states) == 1598
    assert any("no metadata.yaml" in p for p in session.problems)


def test_killed_sqlite_bag_with_write_ahead_log(tmp_path: Path) -> None:
    """Messages still in the -wal file of a killed sqlite3 recorder are read too (rosbags alone misses them)."""
    import sqlite3

    from rosbags.rosbag2 import Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    string = store.types["std_msgs/msg/String"]
    bag = tmp_path / "bag"
    with Writer(bag, version=8) as writer:
        conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for i in range(5):
            writer.write(conn, i, bytes(store.serialize_cdr(string(data=f"m{i}"), "std_msgs/msg/String")))
    db_path = next(bag.glob("*.db3"))
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    db = sqlite3.connect(db_path)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA wal_autocheckpoint=0")
    for i in range(5, 12):
        data = bytes(store.serialize_cdr(string(data=f"m{i}"), "std_msgs/msg/String"))
        db.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)", (i, data))
    db.commit()
    for f in bag.iterdir():  # the files as a crash leaves them: the last writes only in the -wal file
        if f.name != "metadata.yaml":
            shutil.copy(f, crashed / f.name)
    db.close()
    assert (crashed / (db_path.name + "-wal")).stat().st_size > 0
    session = read_session(crashed)
    assert session.topics["/chatter"].count == 12
    assert any("-wal" in p for p in session.problems)


def test_ros1_damaged_message_is_skipped_and_reported(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer as Rosbag1Writer

    noetic = get_typestore(Stores.ROS1_NOETIC)
    T = noetic.types
    path = tmp_path / "damaged.bag"
    with Rosbag1Writer(path) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=noetic)
        for i in range(4):
            msg = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](seq=i, stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                                                frame_id=""),
                name=["a"], position=np.array([i * 1.0]), velocity=np.zeros(0), effort=np.zeros(0))
            data = bytes(noetic.serialize_ros1(msg, "sensor_msgs/msg/JointState"))
            writer.write(conn, (i + 1) * 10**9, data if i != 2 else data[:9])  # one message cut short
    session = read_session(path)
    np.testing.assert_array_equal(session.joint_states.column("a"), [0.0, 1.0, 3.0])
    assert any("1 message(s) on '/joint_states' skipped" in p for p in session.problems)


def test_header_clock_offset_is_measured() -> None:
    """only-a-cube.bag's TF and marker stamps lie 24 days before their log times: the offset says so."""
    session = read_session(shared_data("bags", "ros1", "markers", "only-a-cube.bag"))
    offset_days = session.header_to_log_ns / 86400e9
    assert 24.0 < offset_days < 24.5
    marker = session.markers[0]
    assert abs(marker.marker.stamp_ns + session.header_to_log_ns - marker.log_time_ns) < 86400e9
    pr2 = read_session(shared_data("bags", "ros1", "pr2_joint_states", "joint_states_indexed.bag"))
    assert abs(pr2.header_to_log_ns) < 50_000_000  # recorded live: header stamps within milliseconds


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("mode", ["file", "message"])
def test_zstd_compressed_rosbag2(tmp_path: Path, storage: str, mode: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    bag = tmp_path / "bag"
    writer = Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    writer.set_compression(CompressionMode.FILE if mode == "file" else CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for i in range(50):
            msg = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id=""),
                name=["a"], position=np.array([i * 1.0]), velocity=np.zeros(0), effort=np.zeros(0))
            writer.write(conn, i, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
    session = read_session(bag)
    np.testing.assert_array_equal(session.joint_states.column("a"), np.arange(50.0))


def test_folder_of_split_ros1_bags_reads_as_one(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer as Rosbag1Writer

    noetic = get_typestore(Stores.ROS1_NOETIC)
    T = noetic.types
    folder = tmp_path / "split"
    folder.mkdir()
    for part in range(3):
        with Rosbag1Writer(folder / f"run_{part}.bag") as writer:
            conn = writer.add_connection("joint_states", "sensor_msgs/msg/JointState", typestore=noetic)
            for k in range(10):
                i = part * 10 + k
                msg = T["sensor_msgs/msg/JointState"](
                    header=T["std_msgs/msg/Header"](seq=i, stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                                                    frame_id=""),
                    name=["a"], position=np.array([float(i)]), velocity=np.zeros(0), effort=np.zeros(0))
                writer.write(conn, (i + 1) * 10**9, bytes(noetic.serialize_ros1(msg, "sensor_msgs/msg/JointState")))
    session = read_session(folder)
    assert session.kind == "rosbag1" and session.topics["/joint_states"].count == 30
    np.testing.assert_array_equal(session.joint_states.column("a"), np.arange(30.0))
