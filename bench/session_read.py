"""Session reading speed: JointState and MarkerArray decoding, ours vs rosbags' per-message deserialize_cdr.

Run: ``.venv/bin/python bench/session_read.py [--quick]``. Everything is measured in this process on the same
inputs; CPU time (process_time) is the figure compared, since wall time on a shared machine is noisy.

1. JointState (7 joints, two publishers with disjoint names): ``decode_joint_states`` + merge vs
   ``typestore.deserialize_cdr`` per message.
2. ``read_session`` end to end on a session file (1 kHz joint states + /tf at 100 Hz) written with SessionWriter.
3. MarkerArray of 100 LINE_STRIPs x 50 points: ``decode_marker_messages`` vs ``deserialize_cdr`` (+ conversion of
   the message objects to the same numpy ``Marker``), and the time 10 minutes at 30 Hz (1.8M markers) would take.
4. TFMessage (one transform each): ``decode_tf_messages`` vs ``deserialize_cdr``.
5. ``read_session`` over MarkerArrays end to end, as MB/s of message bytes stage by stage: the scan alone,
   ``read_session`` (markers kept as columns), the same with every ``Marker`` object made, and
   ``read_session_for_replay`` (markers streamed into the planner), the last two also per wall second (the scan
   reads ahead in a thread, so on a free second core wall time is below CPU time); then SessionWriter's write
   rate (what the recorder pays per message).
6. A rosbag2-style MCAP of JointStates only (uncompressed chunks, as ``ros2 bag record`` writes by default), stage
   by stage: the MCAP scan (``BagSource.message_runs``), ``read_session`` end to end, and rosbags' own loop
   (``AnyReader.messages`` + ``deserialize`` per message) as the baseline.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from line_strips import line_strip_array_cdr

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.session import SessionWriter, read_session
from apollo_blender_core.session.decode.jointstate import JOINT_STATE_TYPE, decode_joint_states, merge_joint_states
from apollo_blender_core.session.decode.marker_events import marker_from_message
from apollo_blender_core.session.decode.markers_cdr import decode_marker_blocks, decode_marker_messages
from apollo_blender_core.session.decode.tf import decode_tf_messages
from apollo_blender_core.session.sources.bags import open_bag

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


REPEATS = 5


def timed(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """(result, cpu seconds, wall seconds) of the fastest of REPEATS runs (the box is shared: the best run is
    the one least disturbed by other work)."""
    best: tuple[Any, float, float] | None = None
    for _ in range(REPEATS):
        wall, cpu = time.perf_counter(), time.process_time()
        result = fn()
        run = (result, time.process_time() - cpu, time.perf_counter() - wall)
        if best is None or run[1] < best[1]:
            best = run
        del result, run
    assert best is not None
    return best


def stamp(ns: int) -> Any:
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def joint_state(ns: int, names: list[str], pos: np.ndarray) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=""),
        name=names,
        position=pos,
        velocity=np.zeros(len(names)),
        effort=np.zeros(len(names)),
    )
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def tf_message(ns: int, yaw: float) -> bytes:
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp(ns), frame_id="world"),
        child_frame_id="base_link",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)),
        ),
    )
    return bytes(STORE.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=[tr]), "tf2_msgs/msg/TFMessage"))


def line_strip_array(n_markers: int, n_points: int) -> bytes:
    k, i = np.meshgrid(np.arange(n_points), np.arange(n_markers))
    points = np.stack([0.01 * k, 0.1 * i, np.full(k.shape, 0.5)], axis=-1)
    return line_strip_array_cdr(STORE, points, frame_id="world", ns="paths", color=(1.0, 0.2, 0.1, 1.0),
                                stamp_ns=10**9)


def bench_joint_states(n: int) -> list[tuple[str, str, float, float]]:
    arm = [f"arm_joint_{i}" for i in range(5)]
    grip = ["finger_left", "finger_right"]
    rng = np.random.default_rng(1)
    datas = [
        joint_state(k * 10**6, arm if k % 2 == 0 else grip, rng.normal(size=5 if k % 2 == 0 else 2)) for k in range(n)
    ]
    logs = np.arange(n, dtype=np.int64) * 10**6
    ours, cpu_ours, wall_ours = timed(lambda: merge_joint_states([("/js", decode_joint_states(datas, logs))]))
    ref, cpu_ref, wall_ref = timed(lambda: [STORE.deserialize_cdr(d, "sensor_msgs/msg/JointState") for d in datas])
    assert len(ours) == n and len(ref) == n
    return [
        ("JointState decode", "ours (vectorised)", n / cpu_ours, wall_ours),
        ("JointState decode", "rosbags deserialize_cdr", n / cpu_ref, wall_ref),
    ]


def bench_read_markers(n_arrays: int) -> list[tuple[str, str, float, float]]:
    from apollo_blender_core.planning.marker_stream import read_session_for_replay

    raw = line_strip_array(100, 50)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "markers.mcap"
        with SessionWriter(path) as writer:
            cid = writer.add_topic("/paths", "visualization_msgs/msg/MarkerArray")
            for k in range(n_arrays):
                writer.write(cid, raw, k * 33_333_333)
        _, cpu_scan, wall_scan = timed(lambda: sum(1 for _ in open_bag(path).message_runs()))
        session, cpu, wall = timed(lambda: read_session(path))
        assert len(session.markers) == 100 * n_arrays
        events, cpu_events, wall_events = timed(lambda: read_session(path).markers[:])
        assert len(events) == 100 * n_arrays
        (_, builder), cpu_replay, wall_replay = timed(lambda: read_session_for_replay(path))
        assert builder.num_events == 100 * n_arrays
        megabytes = len(raw) * n_arrays / 1e6
    what = "  the same, message bytes (MB/s)"
    return [("read_session (30 Hz MarkerArray, 100 x 50 pts)", f"{n_arrays} arrays -> markers", 100 * n_arrays / cpu,
             wall),
            (what, "scan only (LZ4, CRC, records)", megabytes / cpu_scan, wall_scan),
            (what, "read_session (markers as columns)", megabytes / cpu, wall),
            (what, "read_session + every Marker made", megabytes / cpu_events, wall_events),
            (what, "read_session_for_replay (+ planner)", megabytes / cpu_replay, wall_replay),
            (what, "read_session, per wall s", megabytes / wall, wall),  # the scan reads ahead on a second core
            (what, "read_session_for_replay, per wall s", megabytes / wall_replay, wall_replay)]


def bench_rosbag2_joint_states(n: int) -> list[tuple[str, str, float, float]]:
    from mcap.writer import CompressionType, Writer
    from rosbags.highlevel import AnyReader

    from apollo_blender_core.session.writer import msgdef_for

    names = [f"joint_{i}" for i in range(7)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rosbag2.mcap"
        with open(path, "wb") as f:
            writer = Writer(f, compression=CompressionType.NONE, chunk_size=768 * 1024)
            writer.start(profile="ros2", library="rosbag2")
            schema = writer.register_schema(JOINT_STATE_TYPE, "ros2msg", msgdef_for(JOINT_STATE_TYPE).encode())
            channel = writer.register_channel("/joint_states", "cdr", schema)
            for k in range(n):
                writer.add_message(channel, k * 10**6, joint_state(k * 10**6, names, np.full(7, k * 1e-3)), k * 10**6)
            writer.finish()

        def scan() -> int:
            items = open_bag(path).message_runs(run_types=(JOINT_STATE_TYPE,))
            return sum(len(item.log_ns) if hasattr(item, "rows") else 1 for item in items)

        def rosbags_loop() -> int:
            count = 0
            with AnyReader([path], default_typestore=STORE) as reader:
                for connection, _, raw in reader.messages():
                    reader.deserialize(raw, connection.msgtype)
                    count += 1
            return count

        scanned, cpu_scan, wall_scan = timed(scan)
        session, cpu_read, wall_read = timed(lambda: read_session(path))
        counted, cpu_ref, wall_ref = timed(rosbags_loop)
        assert scanned == counted == len(session.joint_states) == n
    what = f"rosbag2 MCAP, {n} JointStates"
    return [(what, "scan (message_runs)", n / cpu_scan, wall_scan), (what, "read_session", n / cpu_read, wall_read),
            (what, "rosbags AnyReader + deserialize", n / cpu_ref, wall_ref)]


def bench_write(n: int, n_arrays: int) -> list[tuple[str, str, float, float]]:
    names = [f"joint_{i}" for i in range(7)]
    js_raw = joint_state(0, names, np.zeros(7))
    marker_raw = line_strip_array(100, 50)
    with tempfile.TemporaryDirectory() as tmp:

        def write_js() -> None:
            with SessionWriter(Path(tmp) / "w.mcap") as writer:
                cid = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
                for k in range(n):
                    writer.write(cid, js_raw, k * 10**6)

        def write_markers() -> None:
            with SessionWriter(Path(tmp) / "m.mcap") as writer:
                cid = writer.add_topic("/paths", "visualization_msgs/msg/MarkerArray")
                for k in range(n_arrays):
                    writer.write(cid, marker_raw, k * 33_333_333)

        _, cpu_js, wall_js = timed(write_js)
        _, cpu_m, wall_m = timed(write_markers)
    return [
        ("SessionWriter.write JointState (7 joints)", f"{n} msgs, LZ4 chunks", n / cpu_js, wall_js),
        ("SessionWriter.write MarkerArray (143 kB)", f"{n_arrays} msgs, LZ4 chunks", n_arrays / cpu_m, wall_m),
    ]


def bench_tf(n: int) -> list[tuple[str, str, float, float]]:
    datas = [tf_message(k * 10**6, k * 1e-3) for k in range(n)]
    logs = [k * 10**6 for k in range(n)]
    ours, cpu_ours, wall_ours = timed(lambda: decode_tf_messages(datas, logs))
    ref, cpu_ref, wall_ref = timed(lambda: [STORE.deserialize_cdr(d, "tf2_msgs/msg/TFMessage") for d in datas])
    assert len(ours) == n and len(ref) == n
    return [
        ("TFMessage decode (1 transform)", "ours (vectorised) -> arrays", n / cpu_ours, wall_ours),
        ("TFMessage decode (1 transform)", "rosbags deserialize_cdr", n / cpu_ref, wall_ref),
    ]


def bench_read_session(seconds: int) -> list[tuple[str, str, float, float]]:
    names = [f"joint_{i}" for i in range(7)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        with SessionWriter(path) as writer:
            js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
            tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
            for k in range(seconds * 1000):
                ns = k * 10**6
                writer.write(js, joint_state(ns, names, np.full(7, k * 1e-3)), ns)
                if k % 10 == 0:
                    writer.write(tf, tf_message(ns, k * 1e-3), ns)
        total = seconds * 1000 + seconds * 100
        session, cpu, wall = timed(lambda: read_session(path))
        assert len(session.joint_states) == seconds * 1000
    return [("read_session (1 kHz JointState + 100 Hz TF)", f"{seconds} s session, {total} msgs", total / cpu, wall)]


def bench_markers(n_arrays: int) -> list[tuple[str, str, float, float]]:
    raw = line_strip_array(100, 50)
    datas = [raw] * n_arrays
    logs = list(range(n_arrays))
    events, cpu_ours, wall_ours = timed(lambda: decode_marker_messages("/m", datas, logs, is_array=True))
    assert len(events) == 100 * n_arrays
    n_ref = max(2, n_arrays // 50)

    def rosbags_decode() -> list[Any]:
        out = []
        for d in datas[:n_ref]:
            out.extend(marker_from_message(m) for m in STORE.deserialize_cdr(d, "visualization_msgs/msg/MarkerArray")
                       .markers)
        return out

    ref, cpu_ref, wall_ref = timed(rosbags_decode)
    assert len(ref) == 100 * n_ref
    # what replay uses: each message as one block of columns, no object per marker
    blocks, cpu_cols, wall_cols = timed(lambda: decode_marker_blocks("/m", datas, logs, is_array=True))
    assert sum(len(block) for _, block in blocks) == 100 * n_arrays
    rate_ours, rate_ref, rate_cols = len(events) / cpu_ours, len(ref) / cpu_ref, 100 * n_arrays / cpu_cols
    return [
        ("MarkerArray 100 LINE_STRIPs x 50 pts", "ours -> Marker", rate_ours, wall_ours),
        ("MarkerArray 100 LINE_STRIPs x 50 pts", "rosbags deserialize_cdr -> Marker", rate_ref, wall_ref),
        ("  1.8M markers (10 min at 30 Hz), projected", "ours", 1.8e6 / rate_ours, 0.0),
        ("  1.8M markers (10 min at 30 Hz), projected", "rosbags", 1.8e6 / rate_ref, 0.0),
        ("MarkerArray 100 LINE_STRIPs x 50 pts", "ours -> columns (MarkerBlock, replay)", rate_cols, wall_cols),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller inputs (~10 s)")
    args = parser.parse_args()
    n_js, seconds, n_arrays = (20_000, 5, 200) if args.quick else (100_000, 30, 1000)
    rows = bench_joint_states(n_js) + bench_read_session(seconds) + bench_markers(n_arrays) + bench_tf(n_js // 5)
    rows += bench_read_markers(n_arrays // 2) + bench_write(n_js, n_arrays // 2)
    rows += bench_rosbag2_joint_states(n_js)
    print(f"{'what':<46} {'how':<36} {'rate (per CPU s)':>18} {'wall s':>8}")
    for what, how, rate, wall in rows:
        unit = "s" if what.startswith("  1.8M") else "MB/s" if "MB/s" in what else "/s"
        value = f"{rate:,.0f} {unit}" if unit == "/s" else f"{rate:,.1f} {unit}"
        print(f"{what:<46} {how:<36} {value:>18} {wall:>8.2f}")
    js_ratio = rows[0][2] / rows[1][2]
    marker_ratio = rows[3][2] / rows[4][2]
    columns_ratio = rows[7][2] / rows[4][2]
    tf_ratio = rows[8][2] / rows[9][2]
    print(f"\nratio ours/rosbags: JointState {js_ratio:.1f}x   MarkerArray {marker_ratio:.1f}x (as columns "
          f"{columns_ratio:.0f}x)   TF {tf_ratio:.1f}x")
    scan, read, loop = (row[2] for row in rows[-3:])
    marker_bytes = 143_205 / 1e6  # one MarkerArray of 100 x 50 points
    print(f"rosbag2 JointState MCAP vs rosbags' loop: scan {scan / loop:.1f}x, read_session {read / loop:.1f}x;   "
          f"MarkerArray as columns {rows[7][2] / 100 * marker_bytes:,.0f} MB/s, read_session "
          f"{rows[12][2]:,.0f} MB/s (aim >= 300), replay read {rows[14][2]:,.0f} MB/s (aim >= 300) per CPU s "
          f"({rows[15][2]:,.0f} and {rows[16][2]:,.0f} MB/s per wall s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
