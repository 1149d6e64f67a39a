"""SessionWriter: its output opens in the mcap library and rosbags' AnyReader; crash safety; bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from support.killed_writer import write_then_kill

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session import SessionWriter
from apollo_blender_core.session.format import METADATA_NAME, SESSION_FORMAT, SESSION_VERSION

STORE = get_typestore(Stores.ROS2_HUMBLE)
JointState = STORE.types["sensor_msgs/msg/JointState"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]
String = STORE.types["std_msgs/msg/String"]


def joint_state_cdr(stamp_ns: int, names: list[str], positions: list[float]) -> bytes:
    msg = JointState(
        header=Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""),
        name=names,
        position=np.asarray(positions, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def write_small_session(path: Path) -> None:
    with SessionWriter(path) as writer:
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", qos={"depth": 1000})
        rd = writer.add_topic(
            "/robot_description",
            "std_msgs/msg/String",
            qos={"reliability": "reliable", "durability": "transient_local", "depth": 1},
        )
        writer.write(rd, bytes(STORE.serialize_cdr(String(data="<robot name='r'/>"), "std_msgs/msg/String")), 5)
        for i in range(100):
            writer.write(js, joint_state_cdr(1_000 + i * 1_000_000, ["a", "b"], [i * 0.1, -i * 0.1]), 1_000 + i)
        assert writer.add_asset("package://pkg/meshes/link.stl", b"solid x\nendsolid x\n")
        assert not writer.add_asset("package://pkg/meshes/link.stl", b"other bytes")
        writer.update_info(robot_name="r", missing_meshes=["package://pkg/meshes/gone.dae"])


def test_output_opens_in_mcap_library(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    write_small_session(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == "ros2"
        assert header.library.startswith("apollo_blender")
        summary = reader.get_summary()
        assert summary is not None
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        assert counts == {"/joint_states": 100, "/robot_description": 1}
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        attachments = list(reader.iter_attachments())
        assert [(a.name, a.data) for a in attachments] == [("package://pkg/meshes/link.stl", b"solid x\nendsolid x\n")]
        metadata = [m for m in reader.iter_metadata() if m.name == METADATA_NAME]
        last = metadata[-1].metadata
        assert last["format"] == SESSION_FORMAT
        assert int(last["version"]) == SESSION_VERSION
        assert json.loads(last["topics"])["/joint_states"] == {"type": "sensor_msgs/msg/JointState", "count": 100}
        assert json.loads(last["info"])["missing_meshes"] == ["package://pkg/meshes/gone.dae"]
        assert last["robot_name"] == "r"


def test_output_opens_in_rosbags_anyreader(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    write_small_session(path)
    with AnyReader([path]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/joint_states": 100, "/robot_description": 1}
        desc = next(c for c in reader.connections if c.topic == "/robot_description")
        assert desc.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        positions = []
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                positions.append(list(msg.position))
            else:
                assert msg.data == "<robot name='r'/>"
        assert len(positions) == 100
        np.testing.assert_allclose(positions[7], [0.7, -0.7])


def test_topic_readded_with_same_type_reuses_channel_and_other_type_fails(tmp_path: Path) -> None:
    with SessionWriter(tmp_path / "s.mcap") as writer:
        a = writer.add_topic("/js", "sensor_msgs/msg/JointState")
        assert writer.add_topic("/js", "sensor_msgs/msg/JointState") == a
        with pytest.raises(SessionError, match="'/js' was added as 'sensor_msgs/msg/JointState'"):
            writer.add_topic("/js", "std_msgs/msg/String")


def test_bad_input_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match=r"cannot create session file .*no_such_dir"):
        SessionWriter(tmp_path / "no_such_dir" / "s.mcap")
    with SessionWriter(tmp_path / "s.mcap") as writer:
        with pytest.raises(SessionError, match="no message definition known for 'my_pkg/msg/Nope'"):
            writer.add_topic("/x", "my_pkg/msg/Nope")
        with pytest.raises(SessionError, match="unknown channel id 99"):
            writer.write(99, b"", 0)
        with pytest.raises(SessionError, match="not a ROS 2 name"):
            writer.add_topic("/y", "std_msgs/String")
        odd = writer.add_topic("/z", "std_msgs/msg/String", qos={"durability": "sticky"})  # stored as unknown
        assert odd > 0
        # a custom type with its own definition is fine
        cid = writer.add_topic("/c", "my_pkg/msg/Custom", msgdef="float64 x\n")
        writer.write(cid, b"\x00\x01\x00\x00" + bytes(8), 1)
    with pytest.raises(SessionError, match="is closed"):
        writer.write(cid, b"", 0)


KILL_SCRIPT = textwrap.dedent(
    """
    import sys, time
    from apollo_blender_core.session import SessionWriter
    writer = SessionWriter(sys.argv[1], flush_period_s=0.2)
    cid = writer.add_topic("/chatter", "std_msgs/msg/String")
    payload = b"\\x00\\x01\\x00\\x00" + (6).to_bytes(4, "little") + b"hello\\x00"
    for i in range(200):
        writer.write(cid, payload, 1_000_000 + i)
    print("written", flush=True)
    time.sleep(60)
    """
)


def test_sigkill_leaves_every_flushed_message_readable(tmp_path: Path) -> None:
    """No write for a while after the last message: the background timer must have flushed them."""
    # wait longer than flush_period_s: the timer thread flushes the open chunk
    path = write_then_kill(KILL_SCRIPT, tmp_path / "killed.mcap", ready="written", wait_s=0.8)
    assert os.path.getsize(path) > 0
    from mcap.stream_reader import StreamReader

    messages = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                messages += type(record).__name__ == "Message"
        except Exception:  # the file ends without a footer; every complete chunk came before
            pass
    assert messages == 200


FILL_DISK = textwrap.dedent(
    """
    import resource, signal, sys
    from apollo_blender_core.errors import SessionError
    from apollo_blender_core.session import SessionWriter
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # past the limit a write fails with EFBIG, as on a full disk
    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))
    writer = SessionWriter(sys.argv[1])
    cid = writer.add_topic("/chatter", "std_msgs/msg/String")
    payload = b"\\x00\\x01\\x00\\x00" + (1001).to_bytes(4, "little") + b"x" * 1000 + b"\\x00"
    written = 0
    try:
        for i in range(100_000):
            writer.write(cid, payload, i)
            written += 1
            if i % 50 == 49:
                writer.flush()
    except SessionError as exc:
        print("stopped", written, exc, flush=True)
    try:
        writer.write(cid, payload, 0)
    except SessionError as exc:
        print("refused", exc, flush=True)
    try:
        writer.close()
    except SessionError:
        print("close reported it", flush=True)
    """
)


def test_disk_full_stops_cleanly_and_keeps_what_was_flushed(tmp_path: Path) -> None:
    from apollo_blender_core.session import read_session

    path = tmp_path / "full.mcap"
    done = subprocess.run([sys.executable, "-c", FILL_DISK, str(path)], capture_output=True, text=True, timeout=60)
    lines = done.stdout.splitlines()
    assert lines[0].startswith("stopped ") and "File too large" in lines[0], done.stdout + done.stderr
    assert lines[1].startswith("refused ") and lines[2] == "close reported it"
    written = int(lines[0].split()[1])
    session = read_session(path)
    kept = session.topics["/chatter"].count
    assert 0 < kept <= written and written - kept < 200  # at most the chunk in flight is lost
    assert any("ends early" in p for p in session.problems)


def test_concurrent_writers_lose_nothing(tmp_path: Path) -> None:
    import threading

    from apollo_blender_core.session import read_session

    path = tmp_path / "threads.mcap"
    with SessionWriter(path, flush_period_s=0.05) as writer:
        channels = [writer.add_topic(f"/t{i}", "sensor_msgs/msg/JointState") for i in range(3)]

        def produce(k: int) -> None:
            for i in range(500):
                writer.write(channels[k], joint_state_cdr(i, [f"j{k}"], [float(i)]), i * 1000 + k)
                if i % 100 == 0:
                    writer.update_info(**{f"progress_{k}": i})
                    writer.add_asset(f"package://p/{k}_{i}.stl", b"solid\n")

        threads = [threading.Thread(target=produce, args=(k,)) for k in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    session = read_session(path)
    assert {name: t.count for name, t in session.topics.items()} == {"/t0": 500, "/t1": 500, "/t2": 500}
    assert len(session.assets) == 15 and session.metadata["info"]["progress_2"] == 400
    np.testing.assert_array_equal(session.joint_states.column("j1")[-1], 499.0)
