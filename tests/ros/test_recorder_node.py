"""The recorder node for real: rclpy processes on an isolated loopback domain, a bounded synthetic load, and the
session read back with rosbags, the mcap library and read_session.

Every wait is for an event with a timeout (discovery can take ~3 s here); the only fixed wait is the 3 s of
recording before the SIGKILL, which is what that test is about.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import resource
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import shared_data

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")

from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

PY = sys.executable
TF_AVAILABLE = importlib.util.find_spec("tf2_msgs") is not None
TYPESTORE = get_typestore(Stores.ROS2_KILTED)
DISCOVERY_TIMEOUT_S = 30.0


@dataclass
class Recording:
    out: Path
    log: Path
    returncode: int
    sent: dict[str, int]
    log_text: str


def recorder_command(out: Path, *params: str) -> list[str]:
    args = [PY, "-m", "apollo_blender_ros.recorder", "--ros-args", "-p", f"output:={out}",
            "-p", "status_period_s:=0.5", "-p", "discovery_period_s:=0.2"]
    for param in params:
        args += ["-p", param]
    return args


def wait_for(predicate: object, timeout_s: float, what: str, log: Path | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():  # type: ignore[operator]
            return
        time.sleep(0.05)
    tail = f"; recorder log:\n{log.read_text()[-3000:]}" if log is not None else ""
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}{tail}")


def last_json(path: Path) -> dict[str, object]:
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("{")]
    assert lines, f"no JSON report in {path}: {path.read_text()[-2000:]}"
    result: dict[str, object] = json.loads(lines[-1])
    return result


def stop(process: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout_s: float = 30.0) -> int:
    if process.poll() is None:
        process.send_signal(sig)
    try:
        return process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(5)
        raise AssertionError(f"recorder did not exit within {timeout_s} s of {signal.Signals(sig).name}") from None


MATCHED = re.compile(r"\]: (/\S+): (\d+) publishers? matched")


def give_go_signals(log: Path, go_dir: Path, publishers: dict[str, int], done: threading.Event) -> None:
    """Touch ``go_dir/<topic>.go`` once the recorder logs that its subscription matched the topic's publishers:
    the generator counts a topic's messages only from then on, so none races discovery (a writer can see the
    match before the reader does)."""
    while not done.wait(0.05):
        for topic, count in MATCHED.findall(log.read_text()):
            if int(count) >= publishers.get(topic, 1):
                (go_dir / (topic.replace("/", "_") + ".go")).touch()


def record(
    tmp_path: Path, env: dict[str, str], traffic: list[str], *params: str, publishers: dict[str, int] | None = None,
    traffic_first: bool = False, unrecorded: Collection[str] = (),
) -> Recording:
    """Run the recorder and the synthetic traffic together; after the traffic ends and the recorder has logged
    every message, SIGINT the recorder.

    ``traffic_first``: start the traffic first and the recorder only once it has published its latched topics.
    ``unrecorded``: topics the traffic sends that the recorder must not record (not waited for).
    """
    out, log = tmp_path / "session.mcap", tmp_path / "recorder.log"
    traffic_log, go_dir = tmp_path / "traffic.log", tmp_path / "go"
    go_dir.mkdir()
    done = threading.Event()
    with log.open("wb") as rec_out, traffic_log.open("wb") as traffic_out:
        linger = tmp_path / "traffic.done"
        gen = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.synthetic_traffic", "--go-dir", str(go_dir),
                                "--linger-file", str(linger), "--match-timeout", str(DISCOVERY_TIMEOUT_S), *traffic],
                               env=env, stdout=traffic_out, stderr=subprocess.STDOUT)
        if traffic_first:
            try:
                wait_for(lambda: '"latched"' in traffic_log.read_text() or gen.poll() is not None, 60.0,
                         "the latched messages")
            except AssertionError:
                gen.kill()
                raise
        recorder = subprocess.Popen(recorder_command(out, *params), env=env, stdout=rec_out, stderr=subprocess.STDOUT)
        watcher = threading.Thread(target=give_go_signals, args=(log, go_dir, publishers or {}, done), daemon=True)
        watcher.start()
        try:
            wait_for(lambda: '"sent"' in traffic_log.read_text() or gen.poll() is not None, 90.0, "the traffic")
            done.set()
            report = last_json(traffic_log)
            assert "sent" in report, report
            sent = {str(k): int(v) for k, v in report["sent"].items()}  # type: ignore[attr-defined]
            # the recorder's status line shows per-topic counts: wait until it shows what was sent
            expected = [f"{topic} {count} @" for topic, count in sent.items() if topic not in unrecorded]
            try:
                wait_for(lambda: all(e in log.read_text().rsplit("rec ", 1)[-1] for e in expected), 15.0,
                         f"the recorder to count {sent}")
            except AssertionError as exc:
                raise AssertionError(f"{exc}; recorder log:\n{log.read_text()[-3000:]}") from None
        finally:
            done.set()
            linger.touch()  # the publishers may go now: the recorder has taken every message
            try:
                gen.wait(30)
            except subprocess.TimeoutExpired:
                gen.kill()
            code = stop(recorder)
    return Recording(out, log, code, sent, log.read_text())


def run_until_the_recorder_exits(
    command: list[str], env: dict[str, str], traffic: list[str], log: Path, timeout_s: float, **popen: Any
) -> tuple[int, str, bool]:
    """Run the recorder ``command`` and the synthetic traffic until the recorder exits by itself; returns its
    exit code, its log and whether the traffic was still publishing when it exited."""
    traffic_log = log.with_suffix(".traffic.log")
    with log.open("wb") as rec_out, traffic_log.open("wb") as traffic_out:
        recorder = subprocess.Popen(command, env=env, stdout=rec_out, stderr=subprocess.STDOUT, **popen)
        gen = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.synthetic_traffic", *traffic,
                                "--match-timeout", str(DISCOVERY_TIMEOUT_S)],
                               env=env, stdout=traffic_out, stderr=subprocess.STDOUT)
        try:
            code = recorder.wait(DISCOVERY_TIMEOUT_S + timeout_s)
            still_publishing = gen.poll() is None
        finally:
            gen.kill()
            gen.wait(10)
            if recorder.poll() is None:
                recorder.kill()
    return code, log.read_text(), still_publishing


def mcap_counts(path: Path) -> tuple[Counter[str], int]:
    with path.open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, "the file has no summary: not complete"
        by_channel = summary.statistics.channel_message_counts
        counts = Counter({summary.channels[cid].topic: n for cid, n in by_channel.items()})
        return counts, len(list(reader.iter_attachments()))


_USED_DOMAINS: set[int] = set()


def fresh_domain_env(base: dict[str, str]) -> dict[str, str]:
    """``base`` with a ROS_DOMAIN_ID this module has not used yet. Fast DDS leaves shared-memory port files behind
    when a process dies (and SIGKILL tests make them die); a later participant on the same domain may reuse such a
    stale port and stop receiving a few seconds later. A fresh domain per scenario avoids that."""
    import random

    used = _USED_DOMAINS | {int(base["ROS_DOMAIN_ID"])}
    domain = random.SystemRandom().choice([d for d in range(1, 102) if d not in used])
    _USED_DOMAINS.add(domain)
    env = dict(base)
    env["ROS_DOMAIN_ID"] = str(domain)
    return env


@pytest.fixture
def own_domain(ros_env: dict[str, str]) -> dict[str, str]:
    return fresh_domain_env(ros_env)


@pytest.fixture(scope="module")
def full_recording(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Recording]:
    from conftest import ROS_ENV

    env = dict(os.environ)
    env.update(ROS_ENV)
    env = fresh_domain_env(env)
    ur5 = shared_data("urdf", "ur5")
    traffic = ["--duration", "5", "--joint-rate", "1000", "--split-joints", "--marker-array-rate", "30",
               "--marker-rate", "10", "--description", str(ur5 / "ur_description" / "urdf" / "ur5.urdf"),
               "--late-topic", "/late_marker", "--late-after", "2", "--late-rate", "20"]
    if TF_AVAILABLE:
        traffic += ["--tf-rate", "100", "--tf-static"]
    tmp = tmp_path_factory.mktemp("full")
    yield record(tmp, env, traffic, f"package_paths:=ur_description={ur5 / 'ur_description'}",
                 publishers={"/joint_states": 2})


def test_tf2_msgs_is_built() -> None:
    """TF recording is tested for real: in CI a missing tf2_msgs build is a failure, locally a skip."""
    if not TF_AVAILABLE:
        message = "tf2_msgs is not importable: run 'bash tools/build_tf2_msgs.sh .venv'"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)


def test_sigint_leaves_a_complete_file_with_every_message(full_recording: Recording) -> None:
    rec = full_recording
    assert rec.returncode == 0, rec.log_text[-3000:]
    assert "recording complete" in rec.log_text and "stopped by SIGINT" in rec.log_text
    counts, attachments = mcap_counts(rec.out)
    assert dict(counts) == rec.sent  # exact: nothing lost, nothing duplicated, late topic included
    assert rec.sent["/joint_states"] == 10_000 and rec.sent["/visualization_marker_array"] == 150
    assert rec.sent["/late_marker"] > 0
    if TF_AVAILABLE:
        assert counts["/tf"] == 500 and counts["/tf_static"] == 1
    assert attachments == 14


def test_session_opens_in_rosbags_with_both_joint_subsets_and_the_late_topic(full_recording: Recording) -> None:
    with AnyReader([full_recording.out], default_typestore=TYPESTORE) as reader:
        counts = Counter(conn.topic for conn, _, _ in reader.messages())
        assert dict(counts) == full_recording.sent
        names: set[str] = set()
        joints = [c for c in reader.connections if c.topic == "/joint_states"]
        for i, (conn, _, raw) in enumerate(reader.messages(connections=joints)):
            names.update(reader.deserialize(raw, conn.msgtype).name)
            if i > 200:
                break
        assert names == {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                         "wrist_2_joint", "wrist_3_joint"}  # the reliable and the best-effort publisher
        arrays = [c for c in reader.connections if c.topic == "/visualization_marker_array"]
        conn, _, raw = next(iter(reader.messages(connections=arrays)))
        markers = reader.deserialize(raw, conn.msgtype).markers
        assert len(markers) == 100 and len(markers[0].points) == 50
        if TF_AVAILABLE:
            static = [c for c in reader.connections if c.topic == "/tf_static"]
            conn, _, raw = next(iter(reader.messages(connections=static)))
            assert reader.deserialize(raw, conn.msgtype).transforms[0].child_frame_id == "base_link"
            offered = static[0].ext.offered_qos_profiles  # type: ignore[union-attr]
            assert offered and offered[0].durability.name == "TRANSIENT_LOCAL"


def test_every_ur5_mesh_is_embedded_byte_for_byte(full_recording: Recording) -> None:
    ur5 = shared_data("urdf", "ur5", "ur_description")
    with full_recording.out.open("rb") as handle:
        attachments = {a.name: a.data for a in make_reader(handle).iter_attachments()}
    assert len(attachments) == 14
    for uri, data in attachments.items():
        assert uri.startswith("package://ur_description/meshes/ur5/")
        assert data == (ur5 / uri.removeprefix("package://ur_description/")).read_bytes()


def test_read_session_reads_the_recording(full_recording: Recording) -> None:
    if importlib.util.find_spec("apollo_blender_core.session.reader") is None:
        pytest.skip("read_session (apollo_blender_core.session.reader) has not landed yet")
    from apollo_blender_core.session import read_session

    session = read_session(full_recording.out)
    assert len(session.joint_states.stamps_ns) == 10_000
    assert set(session.joint_states.names) >= {"shoulder_pan_joint", "wrist_3_joint"}
    assert len(session.assets) == 14 and "ur5" in session.robot_description


def test_sigkill_keeps_at_least_two_seconds_of_joint_states(tmp_path: Path, own_domain: dict[str, str]) -> None:
    out, log, traffic_log = tmp_path / "killed.mcap", tmp_path / "rec.log", tmp_path / "traffic.log"
    with log.open("wb") as rec_out, traffic_log.open("wb") as traffic_out:
        recorder = subprocess.Popen(recorder_command(out, "marker_topics:=''", "marker_array_topics:=''"),
                                    env=own_domain, stdout=rec_out, stderr=subprocess.STDOUT)
        gen = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.synthetic_traffic", "--duration", "5",
                                "--joint-rate", "1000", "--marker-array-rate", "0",
                                "--match-timeout", str(DISCOVERY_TIMEOUT_S)],
                               env=own_domain, stdout=traffic_out, stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: '"ready"' in traffic_log.read_text(), DISCOVERY_TIMEOUT_S + 5, "the publisher to match")
            time.sleep(3.0)  # record for 3 s, then the power cut
            recorder.send_signal(signal.SIGKILL)
            recorder.wait(10)
        finally:
            gen.kill()
            gen.wait(10)
            if recorder.poll() is None:
                recorder.kill()
    stamps = []
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    with out.open("rb") as handle:
        try:
            for record in StreamReader(handle).records:
                if isinstance(record, Message) and record.channel_id:
                    stamps.append(record.log_time)
        except Exception:  # the torn end of the file after the kill
            pass
    assert stamps, log.read_text()[-2000:]
    span_s = (max(stamps) - min(stamps)) / 1e9
    assert span_s >= 2.0, f"only {span_s:.2f} s of joint states survived the SIGKILL"
    assert len(stamps) >= 1900
    msg = TYPESTORE.deserialize_cdr(bytes(_first_joint_state(out)), "sensor_msgs/msg/JointState")
    assert len(msg.name) == 6
    if importlib.util.find_spec("apollo_blender_core.session.reader") is not None:
        from apollo_blender_core.session import read_session

        session = read_session(out)
        stamps_ns = session.joint_states.stamps_ns
        assert (stamps_ns[-1] - stamps_ns[0]) / 1e9 >= 2.0


def _first_joint_state(path: Path) -> bytes:
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    with path.open("rb") as handle:
        for record in StreamReader(handle).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            if isinstance(record, Message) and topics.get(record.channel_id) == "/joint_states":
                return record.data
    raise AssertionError("no joint state in the file")


def test_unwritable_output_fails_before_subscribing(tmp_path: Path, ros_env: dict[str, str]) -> None:
    (tmp_path / "file").write_text("not a folder")
    result = subprocess.run(recorder_command(tmp_path / "file" / "x.mcap"), env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "error: output " in result.stderr and "is a file, so no folder can be made under it" in result.stderr
    assert "Traceback" not in result.stderr and "recording /" not in result.stderr


def test_bad_parameter_is_a_clear_error(tmp_path: Path, ros_env: dict[str, str]) -> None:
    result = subprocess.run(recorder_command(tmp_path / "x.mcap", "flush_period_s:=-1"), env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "error: parameter flush_period_s must be > 0" in result.stderr
    assert "Traceback" not in result.stderr


def test_disk_full_mid_run_stops_cleanly_and_keeps_what_was_written(tmp_path: Path, own_domain: dict[str, str]) -> None:
    limit = 1_000_000

    def small_disk() -> None:  # writes past `limit` bytes fail with EFBIG, as on a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = tmp_path / "full.mcap"
    code, text, _ = run_until_the_recorder_exits(
        recorder_command(out, "flush_period_s:=0.2"), own_domain,
        ["--duration", "8", "--joint-rate", "0", "--marker-array-rate", "30"], tmp_path / "rec.log", 20,
        preexec_fn=small_disk)
    assert code == 1, text[-3000:]
    assert "recording FAILED" in text and "cannot write session file" in text and "Traceback" not in text
    assert 0 < out.stat().st_size <= limit
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    kept = 0
    with out.open("rb") as handle:
        try:
            for record in StreamReader(handle).records:
                kept += isinstance(record, Message)
        except Exception:  # the end of the file is torn
            pass
    assert kept >= 1, "the chunks flushed before the disk filled up are readable"


def test_without_tf2_msgs_tf_is_skipped_with_a_warning(tmp_path: Path, own_domain: dict[str, str]) -> None:
    hide_tf2 = ("import sys; sys.modules['tf2_msgs'] = None; sys.modules['tf2_msgs.msg'] = None; "
                "from apollo_blender_ros.recorder import main; sys.exit(main(sys.argv[1:]))")
    args = recorder_command(tmp_path / "notf.mcap", "max_duration_s:=1.0")[3:]  # drop `-m module`
    code, text, _ = run_until_the_recorder_exits(  # max_duration_s counts from the first message: send some
        [PY, "-c", hide_tf2, *args], own_domain, ["--duration", "4", "--joint-rate", "50", "--marker-array-rate", "0"],
        tmp_path / "rec.log", 20)
    assert code == 0, text[-2000:]
    assert "tf2_msgs is not importable: /tf and /tf_static are NOT recorded" in text
    assert "stopped by max_duration_s" in text


def test_a_best_effort_publisher_appearing_later_is_resubscribed(tmp_path: Path, own_domain: dict[str, str]) -> None:
    """A reliable subscription never hears a best-effort publisher: when one appears the recorder resubscribes."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    out, log = tmp_path / "resub.mcap", tmp_path / "rec.log"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(own_domain["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("resubscribe_test", context=context)
    with log.open("wb") as rec_out:
        recorder = subprocess.Popen(recorder_command(out, "marker_topics:=''", "marker_array_topics:=''"),
                                    env=own_domain, stdout=rec_out, stderr=subprocess.STDOUT)
        try:
            reliable = node.create_publisher(JointState, "/joint_states", QoSProfile(depth=100))
            wait_for(lambda: "/joint_states: 1 publisher matched" in log.read_text(), DISCOVERY_TIMEOUT_S,
                     "the reliable match", log)
            assert "qos reliable/volatile" in log.read_text()
            best_effort = node.create_publisher(
                JointState, "/joint_states", QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
            wait_for(lambda: "resubscribed as best_effort/volatile" in log.read_text()
                     and "/joint_states: 2 publishers matched" in log.read_text(), DISCOVERY_TIMEOUT_S,
                     "the resubscription", log)
            wait_for(lambda: reliable.get_subscription_count() >= 1 and best_effort.get_subscription_count() >= 1,
                     DISCOVERY_TIMEOUT_S, "both publishers to match", log)
            for k in range(20):
                reliable.publish(JointState(name=["a"], position=[float(k)]))
                best_effort.publish(JointState(name=["b"], position=[float(k)]))
                time.sleep(0.005)
            wait_for(lambda: "/joint_states 40 @" in log.read_text().rsplit("rec ", 1)[-1], 15.0, "40 messages", log)
        finally:
            code = stop(recorder)
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    assert code == 0, log.read_text()[-2000:]
    with AnyReader([out], default_typestore=TYPESTORE) as reader:
        names = Counter(reader.deserialize(raw, conn.msgtype).name[0] for conn, _, raw in reader.messages())
    assert names == {"a": 20, "b": 20}


def test_sigterm_completes_the_file(tmp_path: Path, own_domain: dict[str, str]) -> None:
    out, log = tmp_path / "term.mcap", tmp_path / "rec.log"
    with log.open("wb") as rec_out:
        recorder = subprocess.Popen(recorder_command(out), env=own_domain, stdout=rec_out, stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: "| queue " in log.read_text(), 30.0, "a status line", log)
        finally:
            code = stop(recorder, signal.SIGTERM)
    assert code == 0, log.read_text()[-2000:]
    assert "stopped by SIGTERM" in log.read_text()
    with out.open("rb") as handle:
        assert make_reader(handle).get_summary() is not None


def test_max_duration_counts_from_the_first_message_and_bounds_the_span(
    tmp_path: Path, own_domain: dict[str, str]
) -> None:
    """The publisher keeps going past the limit: the recorder stops by itself, and the messages it kept span
    max_duration_s (first to last log time), not max_duration_s plus the discovery time or the final drain."""
    limit_s = 2.0
    out = tmp_path / "bounded.mcap"
    code, text, still_publishing = run_until_the_recorder_exits(
        recorder_command(out, f"max_duration_s:={limit_s}", "marker_topics:=''", "marker_array_topics:=''"),
        own_domain, ["--duration", str(limit_s + 4), "--joint-rate", "200", "--marker-array-rate", "0"],
        tmp_path / "rec.log", limit_s + 15)
    assert code == 0 and "stopped by max_duration_s" in text, text[-3000:]
    assert still_publishing, "the recorder stopped by itself while messages kept coming"
    with out.open("rb") as handle:
        log_times = [message.log_time for _, _, message in make_reader(handle).iter_messages()]
    assert len(log_times) >= 200 * limit_s * 0.5, text[-3000:]
    span_s = (max(log_times) - min(log_times)) / 1e9
    assert abs(span_s - limit_s) <= 0.2, f"recorded {span_s:.3f} s with max_duration_s:={limit_s}"
