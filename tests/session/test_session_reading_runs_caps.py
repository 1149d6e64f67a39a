"""Reading shortcuts that must not change what is read: the joint-state runs of one MCAP chunk, split by other
topics' messages, come as one run with every message in order (against the same file read message by message);
a cloud decoded with ``max_points`` holds exactly the evenly spaced points of the full decoding; a scan's rays
and points match the per-ray formula for valid, NaN, infinite and out-of-range returns."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from support.display_messages import STORE, T, cdr, header, laser_scan, point_cloud2

from apollo_blender_core.session import SessionWriter
from apollo_blender_core.session.decode.jointstate import JOINT_STATE_TYPE
from apollo_blender_core.session.decode.laserscan import LASER_SCAN_TYPE, decode_laser_scan
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, decode_point_cloud2, evenly_spaced
from apollo_blender_core.session.sources.bags import open_bag
from apollo_blender_core.session.sources.records import MessageRun

S = 1_000_000_000


def write_interleaved(path: Path) -> None:
    """3 s of 1 kHz joint states with a 40 Hz scan between them (every 25th message)."""
    names = [f"j{i}" for i in range(3)]
    scan = cdr(laser_scan([1.0, 2.0, 3.0], [1, 2, 3]), LASER_SCAN_TYPE)
    with SessionWriter(path) as writer:
        joints = writer.add_topic("/joint_states", JOINT_STATE_TYPE)
        scans = writer.add_topic("/scan", LASER_SCAN_TYPE)
        for k in range(3000):
            msg = T["sensor_msgs/msg/JointState"](header=header(1, k, ""), name=names,
                                                  position=np.full(3, k * 1e-3), velocity=np.zeros(0),
                                                  effort=np.zeros(0))
            writer.write(joints, cdr(msg, JOINT_STATE_TYPE), S + k * 1_000_000)
            if k % 25 == 0:
                writer.write(scans, scan, S + k * 1_000_000)


def test_runs_of_a_chunk_come_whole_and_in_order(tmp_path: Path) -> None:
    path = tmp_path / "interleaved.mcap"
    write_interleaved(path)
    with open(path, "rb") as f:
        chunks = len(make_reader(f).get_summary().chunk_indexes)  # type: ignore[union-attr]
    expected: dict[str, list[tuple[int, bytes]]] = {}
    for topic, log_ns, data in open_bag(path).messages():
        expected.setdefault(topic, []).append((log_ns, data))
    got: dict[str, list[tuple[int, bytes]]] = {}
    runs = 0
    for item in open_bag(path).message_runs(None, run_types=(JOINT_STATE_TYPE,)):
        if isinstance(item, MessageRun):
            runs += 1
            assert item.topic == "/joint_states"
        for topic, log_ns, data in item.messages() if isinstance(item, MessageRun) else (item,):
            got.setdefault(topic, []).append((log_ns, data))
    assert got == expected
    assert len(expected["/joint_states"]) == 3000 and len(expected["/scan"]) == 120
    assert 1 <= runs <= chunks < 120  # without gathering, every scan would start a new run


def test_capped_cloud_holds_the_evenly_spaced_finite_points() -> None:
    rng = np.random.default_rng(5)
    xyzi = rng.uniform(-5, 5, (4, 250, 4)).astype("<f4")
    xyzi[rng.random((4, 250)) < 0.2, 1] = np.nan  # holes, as an organised cloud marks them
    fields = [(name, 4 * i, 7, 1) for i, name in enumerate(("x", "y", "z", "intensity"))]
    data = cdr(point_cloud2(4, 250, fields, 16, 16 * 250, xyzi.tobytes()), POINT_CLOUD2_TYPE)
    full = decode_point_cloud2(data)
    assert 0 < len(full) < 1000
    for cap in (1, 7, 300, len(full), 5000):
        capped = decode_point_cloud2(data, max_points=cap)
        keep = evenly_spaced(len(full), cap)
        assert len(capped) == min(cap, len(full))
        np.testing.assert_array_equal(capped.points, full.points[keep])
        assert full.intensity is not None and capped.intensity is not None
        np.testing.assert_array_equal(capped.intensity, full.intensity[keep])


def test_scan_points_follow_the_ray_formula() -> None:
    ranges = [1.0, float("nan"), 2.5, float("inf"), 0.05, 9.0, 7.5, -float("inf")]
    intensities = [float(i) for i in range(len(ranges))]
    for range_max in (8.0, math.inf):
        msg = laser_scan(ranges, intensities, range_max=range_max)
        scan = decode_laser_scan(cdr(msg, LASER_SCAN_TYPE))
        parsed = STORE.deserialize_cdr(cdr(msg, LASER_SCAN_TYPE), LASER_SCAN_TYPE)
        valid = [i for i, r in enumerate(ranges) if math.isfinite(r) and parsed.range_min <= r <= parsed.range_max]
        assert scan.rays.tolist() == valid
        assert scan.intensity is not None and scan.intensity.tolist() == [intensities[i] for i in valid]
        for ray, point in zip(valid, scan.points, strict=True):
            angle = float(parsed.angle_min) + ray * float(parsed.angle_increment)
            r = float(np.float32(ranges[ray]))
            np.testing.assert_allclose(point, [r * math.cos(angle), r * math.sin(angle), 0.0], rtol=0, atol=1e-12)
