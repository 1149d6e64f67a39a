"""repair_session on files cut by a SIGKILL; convert_bag and the CLI (convert, info, session repair/extract-assets)."""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from support.killed_writer import write_then_kill

from apollo_blender_core.cli import main
from apollo_blender_core.errors import SessionError
from apollo_blender_core.session import read_session, repair_session

RECORDER_LIKE = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    from apollo_blender_core.session import SessionWriter
    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    writer = SessionWriter(sys.argv[1], flush_period_s=0.2)
    writer.add_asset("package://p/m.stl", b"solid m\\nendsolid m\\n")
    cid = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    i = 0
    while True:
        ns = time.time_ns()
        msg = T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                            nanosec=ns % 10**9), frame_id=""),
            name=["a", "b"], position=np.array([i * 1.0, 2.0]), velocity=np.zeros(0), effort=np.zeros(0))
        writer.write(cid, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState")), ns)
        i += 1
        if i == 200:
            print("running", flush=True)
        time.sleep(0.002)
    """
)


def killed_session(tmp_path: Path) -> Path:
    """A session whose writer was SIGKILLed about 1.5 s into writing joint states at ~400 Hz."""
    return write_then_kill(RECORDER_LIKE, tmp_path / "killed.mcap", ready="running", wait_s=1.0)


def test_sigkilled_session_reads_and_repairs(tmp_path: Path) -> None:
    path = killed_session(tmp_path)
    with open(path, "rb") as f, pytest.raises(Exception):  # noqa: B017 - the mcap library's error kind varies
        make_reader(f).get_summary()
    partial = read_session(path)
    n = len(partial.joint_states)
    assert n >= 200  # everything flushed up to ~0.2 s before the kill
    span_s = (partial.joint_states.stamps_ns[-1] - partial.joint_states.stamps_ns[0]) / 1e9
    assert span_s > 0.5
    assert partial.assets == {"package://p/m.stl": b"solid m\nendsolid m\n"}
    np.testing.assert_array_equal(partial.joint_states.positions[:, 0], np.arange(n))  # no gap, no torn message

    fixed = tmp_path / "fixed.mcap"
    report = repair_session(path, fixed)
    assert report.messages == n and report.attachments == 1 and not report.complete
    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and sum(summary.statistics.channel_message_counts.values()) == n
    with AnyReader([fixed]) as reader:
        assert sum(1 for _ in reader.messages()) == n
    repaired = read_session(fixed)
    assert repaired.problems == []
    assert repaired.metadata["topics"]["/joint_states"]["count"] == n
    assert "repaired" in repaired.metadata["info"]
    np.testing.assert_array_equal(repaired.joint_states.positions, partial.joint_states.positions)


def test_repair_refuses_bad_input(tmp_path: Path) -> None:
    text = tmp_path / "x.mcap"
    text.write_text("not mcap")
    with pytest.raises(SessionError, match="is not an MCAP file"):
        repair_session(text, tmp_path / "out.mcap")
    with pytest.raises(SessionError, match="other than"):
        repair_session(text, text)
    with pytest.raises(SessionError, match="no such session file"):
        repair_session(tmp_path / "nope.mcap", tmp_path / "out.mcap")


def test_cli_convert_ros1_with_urdf_then_info_and_extract(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = shared_data("bags", "ros1", "pr2_joint_states", "joint_states_indexed.bag")
    urdf = shared_data("bags", "ros1", "pr2_joint_states", "pr2.urdf")
    pkg = shared_data("urdf", "pr2", "moveit_resources_pr2_description", "urdf")
    out = tmp_path / "pr2.mcap"
    assert main(["convert", str(bag), "-o", str(out), "--urdf", str(urdf), f"--package-path=pr2_description={pkg}",
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "1599 messages on 2 topics" in printed and "robot 'pr2'" in printed
    session = read_session(out)
    assert session.is_session and session.robot_name == "pr2"
    assert len(session.joint_states) == 1598 and len(session.joint_states.names) == 42
    assert any(uri.endswith(".dae") for uri in session.assets)
    assert any(uri.endswith((".tif", ".png")) for uri in session.assets)  # textures the DAE files reference
    missing = session.metadata["info"]["missing_meshes"]
    assert missing and all("normals" in uri for uri in missing)  # the deliberately absent bump maps only
    with AnyReader([out]) as reader:  # the session is a valid ROS 2 bag
        conn = next(c for c in reader.connections if c.topic == "/joint_states")
        first = reader.deserialize(next(iter(reader.messages([conn])))[2], conn.msgtype)
        assert len(first.name) == 42

    assert main(["info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["topics"]["/joint_states"]["count"] == 1598
    assert 99 < info["topics"]["/joint_states"]["rate_hz"] < 101
    assert info["robot"] == "pr2" and len(info["joints"]) == 42 and info["attachments"]["count"] == len(session.assets)

    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "/joint_states" in text and "42 in 1598 states" in text

    folder = tmp_path / "assets"
    assert main(["session", "extract-assets", str(out), "-o", str(folder)]) == 0
    assert "--package-path pr2_description=" in capsys.readouterr().out
    assert len([p for p in folder.rglob("*") if p.is_file()]) == len(session.assets)


def test_cli_convert_ros2_bag_uses_its_robot_description(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = shared_data("bags", "derived", "pr2_joint_states_sqlite3")
    pkg = shared_data("urdf", "pr2", "moveit_resources_pr2_description", "urdf")
    out = tmp_path / "s.mcap"
    assert main(["convert", str(bag), "-o", str(out), f"--package-path=pr2_description={pkg}", "--quiet"]) == 0
    session = read_session(out)
    assert session.topics["/robot_description"].count == 1
    assert len(session.assets) > 40
    assert session.topics["/robot_description"].qos  # transient-local QoS carried over


def test_cli_convert_tf_bag_renames_legacy_type(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = shared_data("bags", "ros1", "turtlesim_tf", "example-bz2.bag")
    out = tmp_path / "tf.mcap"
    assert main(["convert", str(bag), "-o", str(out), "--quiet"]) == 0
    assert "no /robot_description" in capsys.readouterr().out
    session = read_session(out)
    assert session.topics["/tf"].type == "tf2_msgs/msg/TFMessage" and session.topics["/tf"].count == 2688
    original = read_session(bag)
    stamp = (original.start_ns + original.end_ns) // 2
    want = original.tf.lookup("world", "carrot", stamp)
    np.testing.assert_allclose(session.tf.lookup("world", "carrot", stamp), want)


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path / "nope.bag")]) == 1
    assert capsys.readouterr().err.startswith("error: no such bag or session")
    assert main(["session", "repair", str(tmp_path / "nope.mcap"), "-o", str(tmp_path / "o.mcap")]) == 1
    assert "error: no such session file" in capsys.readouterr().err
    broken = shared_data("bags", "ros1", "markers", "bag-with-empty-message-definition.bag")
    assert main(["convert", str(broken), "-o", str(tmp_path / "b.mcap"), "--quiet"]) == 1
    assert "empty message definition" in capsys.readouterr().err


def test_cli_repair(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = killed_session(tmp_path)
    out = tmp_path / "ok.mcap"
    assert main(["session", "repair", str(path), "-o", str(out)]) == 0
    assert "was damaged" in capsys.readouterr().out
    assert os.path.getsize(out) > 0 and read_session(out).problems == []


CONVERTED = [
    ("ros2", "rosbag2_talker", "sqlite3", "talker"),
    ("ros1", "turtlesim_tf", "example.bag"),
    ("ros2", "rosbags_rs_alltypes", "test_bag_mcap"),
]


@pytest.mark.parametrize("bag", CONVERTED)
def test_converted_bags_decode_completely_in_rosbags(tmp_path: Path, bag: tuple[str, ...]) -> None:
    """Every message of a converted bag decodes with the definitions stored in the session, also where the
    source bag carries wrong ones (rosbag2_talker's sqlite3 file stores a one-line rcl_interfaces/Log)."""
    from apollo_blender_core.session.convert import convert_bag

    source = shared_data("bags", *bag)
    out = tmp_path / "out.mcap"
    report = convert_bag(source, out)
    with AnyReader([out]) as reader:
        decoded = sum(1 for c, _, d in reader.messages() if reader.deserialize(d, c.msgtype) is not None)
    assert decoded == report.messages == sum(t.count for t in read_session(source).topics.values())
    if bag[1] == "rosbag2_talker":
        assert any("stored the foxy definition" in p for p in report.problems)


def test_repair_skips_a_damaged_chunk_in_the_middle(tmp_path: Path) -> None:
    from apollo_blender_core.session import SessionWriter

    path = tmp_path / "rot.mcap"
    payload = b"\x00\x01\x00\x00" + (6).to_bytes(4, "little") + b"hello\x00"
    with SessionWriter(path) as w:
        cid = w.add_topic("/chatter", "std_msgs/msg/String")
        for i in range(300):
            w.write(cid, payload, i)
            if i % 100 == 99:
                w.flush()
    with open(path, "rb") as f:
        second = make_reader(f).get_summary().chunk_indexes[1]
    data = bytearray(path.read_bytes())
    middle = second.chunk_start_offset + second.chunk_length // 2
    data[middle : middle + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))
    fixed = tmp_path / "fixed.mcap"
    report = repair_session(path, fixed)
    assert report.messages == 200 and not report.complete
    assert any(f"chunk at byte {second.chunk_start_offset} cannot be read" in p for p in report.problems)
    assert read_session(fixed).topics["/chatter"].count == 200


def test_cli_convert_json_and_session_convert(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = shared_data("bags", "ros1", "turtlesim_tf", "example-bz2.bag")
    out = tmp_path / "tf.mcap"
    assert main(["session", "convert", str(bag), "-o", str(out), "--quiet", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)  # the summary alone on stdout
    assert data["output"] == str(out) and data["topics"]["/tf"] == 2688 and data["robot_name"] is None


def test_cli_old_spellings_work_and_say_so_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = shared_data("bags", "ros1", "turtlesim_tf", "example-bz2.bag")
    session = tmp_path / "tf.mcap"
    assert main(["convert", str(bag), "-o", str(session), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["session", "repair", str(session), str(tmp_path / "fixed.mcap")]) == 0
    captured = capsys.readouterr()
    assert captured.err.count("note: OUT as a positional argument is now -o/--output OUT\n") == 1
    assert (tmp_path / "fixed.mcap").is_file() and "was already complete" in captured.out
    assert main(["session", "repair", str(session), str(tmp_path / "a.mcap"), "-o", str(tmp_path / "b.mcap")]) == 1
    assert "error: give OUT.mcap once" in capsys.readouterr().err
    assert main(["session", "repair", str(session)]) == 1
    assert capsys.readouterr().err == "error: give -o OUT.mcap, where to write\n"
