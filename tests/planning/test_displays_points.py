"""Point displays (PointCloud2, LaserScan): world points against a point-by-point TF reference, the header stamp
(not the log time) as the TF time, frame spans with decay and replacement, RViz colouring, decimation bounds."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_messages import cdr, laser_scan, point_cloud2
from support.display_scenes import S, T_world, frames, moving_lookup, rviz_rainbow, sorted_rows, transform_points

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.planning.displays import (
    SHOWN_FOREVER,
    DisplayMessages,
    DisplayOptions,
    PointSet,
    plan_displays,
)
from apollo_blender_core.planning.displays.model import DECAY_ALL, parse_decay
from apollo_blender_core.session.decode.display_decoders import decode_display
from apollo_blender_core.session.decode.laserscan import LASER_SCAN_TYPE, LaserScan
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, PointCloud

RNG = np.random.default_rng(11)
RAMP_ATOL = 3e-4  # the colour maps' linear colours come from a table (an 8-bit step is 1/255)


def cloud(points: Any, *, frame: str = "sensor", stamp_ns: int = 0, rgb: Any = None, alpha: Any = None,
          intensity: Any = None) -> PointCloud:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rgb, alpha, intensity = (None if a is None else np.asarray(a, dtype=np.float32) for a in (rgb, alpha, intensity))
    return PointCloud(frame, stamp_ns, p, rgb, alpha, intensity, 1, p.shape[0], ())


def topic(messages: list[Any], log_times_s: list[float], name: str = "/cloud",
          msgtype: str = POINT_CLOUD2_TYPE) -> DisplayMessages:
    return DisplayMessages(name, msgtype, np.array([round(t * S) for t in log_times_s], np.int64), messages)


def plan_one(messages: DisplayMessages, fps: int = 10, seconds: float = 3.0, **kw: Any) -> Any:
    stamps, numbers = frames(fps, seconds)
    options = DisplayOptions(**kw)
    (track,) = plan_displays([messages], stamps, numbers, "world", moving_lookup, kw.pop("_offset", 0), options)
    return track


def shown_at(geometry: PointSet, frame: int) -> np.ndarray:
    start, end = geometry.point_frames()
    return np.asarray(geometry.points[(start <= frame) & (frame < end)], dtype=np.float64)


def test_world_points_match_a_point_by_point_tf_at_the_header_stamp() -> None:
    clouds, logs = [], []
    for k in range(4):
        log_ns = round((0.35 + 0.5 * k) * S)
        clouds.append(cloud(RNG.uniform(-3, 3, (50, 3)), stamp_ns=log_ns - S // 2))  # stamped 0.5 s before logging
        logs.append(log_ns / S)
    track = plan_one(topic(clouds, logs))
    g = track.geometry
    assert track.kind == "points" and track.collection_name == "displays/cloud" and track.problems == []
    assert g.counts.tolist() == [50] * 4 and track.counts.kept == 4 and track.counts.points_kept == 200
    at_header = np.concatenate([transform_points(T_world("sensor", c.stamp_ns), c.points) for c in clouds])
    at_log = np.concatenate([transform_points(T_world("sensor", round(t * S)), c.points)
                             for c, t in zip(clouds, logs, strict=True)])
    assert np.abs(at_header - at_log).max() > 0.3  # the frame moves enough for the wrong stamp to show
    np.testing.assert_allclose(g.points, at_header, atol=1e-5)


def test_header_to_log_offset_and_stamp_zero_meaning_latest() -> None:
    sim_ns = 1000 * S  # header stamps on a simulated clock 1000 s ahead of log time
    stamped = cloud([[1.0, 0.0, 0.0]], stamp_ns=sim_ns + round(0.7 * S))
    latest = cloud([[1.0, 0.0, 0.0]], stamp_ns=0)
    stamps, numbers = frames(10, 3.0)
    (track,) = plan_displays([topic([stamped, latest], [1.2, 2.0])], stamps, numbers, "world", moving_lookup,
                             header_to_log_ns=-sim_ns)
    np.testing.assert_allclose(track.geometry.points[0], transform_points(T_world("sensor", round(0.7 * S)),
                                                                          [[1, 0, 0]])[0], atol=1e-5)
    np.testing.assert_allclose(track.geometry.points[1], transform_points(T_world("sensor", 2 * S),
                                                                          [[1, 0, 0]])[0], atol=1e-5)


def test_decay_zero_replaces_at_the_next_message_and_decay_keeps_for_seconds() -> None:
    clouds = [cloud([[k, 0, 0]], frame="world") for k in range(4)]
    logs = [0.15, 0.51, 0.52, 1.0]  # frames at 0.1 s steps, numbered from 1 (frame 1 = 0.0 s)
    g = plan_one(topic(clouds, logs)).geometry
    # message 2 (0.52 s) replaces message 1 (0.51 s) before any frame shows message 1: it is never shown
    assert g.log_times_ns.tolist() == [round(0.15 * S), round(0.52 * S), S]
    assert g.start_frame.tolist() == [3, 7, 11] and g.end_frame.tolist() == [7, 11, SHOWN_FOREVER]
    for frame, x in ((1, None), (2, None), (3, 0), (6, 0), (7, 2), (10, 2), (11, 3), (31, 3)):
        shown = shown_at(g, frame)
        assert (shown[:, 0].tolist() == [x]) if x is not None else shown.size == 0, frame
    g = plan_one(topic(clouds, logs), decay_s=0.25).geometry
    assert g.start_frame.tolist() == [3, 7, 7, 11] and g.end_frame.tolist() == [5, 9, 9, 14]
    assert sorted(shown_at(g, 8)[:, 0].tolist()) == [1, 2]  # decaying clouds accumulate


def test_what_arrives_before_the_second_frame_shows_on_the_first() -> None:
    # a log's topics start microseconds apart: the first frame must not miss the scan that came just after it
    clouds = [cloud([[k, 0, 0]], frame="world") for k in range(3)]
    g = plan_one(topic(clouds, [0.000003, 0.099, 0.1])).geometry  # frames 0.1 s apart: frame 2 is at 0.1 s
    # message 1 replaces message 0 within the first frame; message 2 arrives on the second frame's time
    assert g.start_frame.tolist() == [1, 2] and g.end_frame.tolist() == [2, SHOWN_FOREVER]
    assert shown_at(g, 1)[:, 0].tolist() == [1] and shown_at(g, 2)[:, 0].tolist() == [2]
    g = plan_one(topic(clouds, [0.000003, 0.05, 0.25]), decay_s=0.12).geometry
    assert sorted(shown_at(g, 1)[:, 0].tolist()) == [0, 1]  # both arrived within the first frame
    assert sorted(shown_at(g, 2)[:, 0].tolist()) == [0, 1]
    assert shown_at(g, 3).size == 0 and shown_at(g, 4)[:, 0].tolist() == [2]


def test_decay_all_keeps_every_message_up_to_the_frame() -> None:
    clouds = [cloud([[k, 0, 0]], frame="world") for k in range(4)]
    logs = [0.15, 0.51, 0.52, 1.0]
    g = plan_one(topic(clouds, logs), decay_s=parse_decay("all")).geometry
    assert g.end_frame.tolist() == [SHOWN_FOREVER] * 4 and g.start_frame.tolist() == [3, 7, 7, 11]
    for frame, xs in ((2, []), (3, [0]), (7, [0, 1, 2]), (31, [0, 1, 2, 3])):
        assert sorted(shown_at(g, frame)[:, 0].tolist()) == xs, frame
    assert parse_decay(" ALL ") == DECAY_ALL and parse_decay("2.5") == 2.5 and parse_decay(0) == 0.0
    for bad in ("-1", "soon", "nan", "inf"):
        with pytest.raises(ReplayError, match=r"decay .*seconds >= 0"):
            parse_decay(bad)


def test_a_frame_without_tf_is_skipped_counted_and_reported() -> None:
    messages = [cloud([[0, 0, 0]], frame="world"), cloud([[1, 1, 1]], frame="camera"), cloud([[2, 2, 2]])]
    track = plan_one(topic(messages, [0.0, 1.0, 2.0]))
    assert track.counts.skipped_unresolved == 1 and track.counts.kept == 2
    assert len(track.problems) == 1 and "'camera'" in track.problems[0] and "fixed frame 'world'" in track.problems[0]
    assert track.geometry.end_frame[0] == track.geometry.start_frame[1]  # the skipped one replaces nothing


def test_colour_modes_rgb_intensity_axis_and_flat() -> None:
    points = RNG.uniform(-1, 1, (30, 3))
    rgb = RNG.uniform(0, 1, (30, 3))
    intensity = RNG.uniform(5, 50, 30)
    messages = [cloud(points, frame="world", rgb=rgb, alpha=np.full(30, 0.5), intensity=intensity)]
    auto = plan_one(topic(messages, [0.0]), alpha=0.8).geometry.colors
    np.testing.assert_allclose(auto[:, :3], srgb_to_linear(rgb), atol=1e-6)
    np.testing.assert_allclose(auto[:, 3], 0.4, atol=1e-6)
    whole = {"color_map": "rainbow", "color_percentiles": (0.0, 100.0)}  # min..max onto RViz's ramp
    by_intensity = plan_one(topic(messages, [0.0]), color_mode="intensity", **whole).geometry.colors
    v = (intensity - intensity.min()) / (intensity.max() - intensity.min())
    np.testing.assert_allclose(by_intensity[:, :3], srgb_to_linear([rviz_rainbow(x) for x in v]), atol=RAMP_ATOL)
    given = plan_one(topic(messages, [0.0]), color_mode="intensity", color_map="rainbow",
                     color_range=(0.0, 100.0)).geometry.colors
    np.testing.assert_allclose(given[:, :3], srgb_to_linear([rviz_rainbow(x / 100) for x in intensity]), atol=RAMP_ATOL)
    z = points[:, 2]
    by_z = plan_one(topic(messages, [0.0]), color_mode="axis", **whole).geometry.colors
    np.testing.assert_allclose(by_z[:, :3], srgb_to_linear([rviz_rainbow(x) for x in (z - z.min()) / np.ptp(z)]),
                               atol=RAMP_ATOL)
    flat = plan_one(topic(messages, [0.0]), color_mode="flat", flat_color=(1.0, 0.5, 0.0)).geometry.colors
    np.testing.assert_allclose(flat, np.tile(np.append(srgb_to_linear([1.0, 0.5, 0.0]), 1.0), (30, 1)), atol=1e-6)


def test_axis_colouring_uses_fixed_frame_coordinates() -> None:
    points = RNG.uniform(-1, 1, (20, 3))
    track = plan_one(topic([cloud(points, stamp_ns=S)], [1.0]), color_mode="axis", axis="z", color_range=(0, 1),
                     color_map="rainbow")
    world_z = transform_points(T_world("sensor", S), points)[:, 2]
    assert np.ptp(world_z - points[:, 2]) > 0.1  # the sensor frame is turned: local z differs from world z
    np.testing.assert_allclose(track.geometry.colors[:, :3], srgb_to_linear([rviz_rainbow(x) for x in world_z]),
                               atol=RAMP_ATOL)


def test_voxel_and_per_message_caps() -> None:
    corners = np.array([[0.01, 0.01, 0.01], [0.05, 0.02, 0.08], [0.15, 0.0, 0.0], [0.18, 0.09, 0.02],
                        [-0.05, 0.0, 0.0]])
    g = plan_one(topic([cloud(corners, frame="world")], [0.0]), voxel_size_m=0.1).geometry
    np.testing.assert_allclose(g.points, corners[[0, 2, 4]], atol=1e-7)  # the first point of each 10 cm voxel
    many = RNG.uniform(-1, 1, (1000, 3))
    g = plan_one(topic([cloud(many, frame="world")], [0.0]), max_points_per_message=300).geometry
    assert g.counts.tolist() == [300]
    np.testing.assert_allclose(g.points, many[(np.arange(300) * 1000) // 300], atol=1e-6)  # evenly spaced


def test_time_stride_keeps_one_message_per_stride() -> None:
    clouds = [cloud([[k, 0, 0]], frame="world") for k in range(30)]
    track = plan_one(topic(clouds, [0.1 * k for k in range(30)]), fps=30, time_stride_s=0.5)
    assert track.geometry.points[:, 0].tolist() == [0, 5, 10, 15, 20, 25]
    assert track.counts.kept == 6 and track.counts.skipped_stride == 24


def test_the_points_budget_bounds_a_long_cloud_stream() -> None:
    n_messages, per_message, budget = 600, 500, 40_000
    block = RNG.uniform(-1, 1, (per_message, 3))
    clouds = [cloud(block + np.array([k, 0, 0]), frame="world") for k in range(n_messages)]
    track = plan_one(topic(clouds, [0.1 * k for k in range(n_messages)]), fps=10, seconds=60,
                     max_points_per_topic=budget)
    g = track.geometry
    assert 0.4 * budget < g.points.shape[0] <= budget
    kept_x = np.round(g.points[np.cumsum(g.counts) - 1, 0] - block[-1, 0]).astype(int)
    stride = int(kept_x[1] - kept_x[0])
    assert stride > 1 and kept_x.tolist() == list(range(0, n_messages, stride))  # every k-th message
    assert f"every {stride}th" in track.problems[0]
    assert np.all(g.start_frame[1:] == g.end_frame[:-1])  # each kept cloud shown until the next kept one


def test_laser_scans_from_cdr_bytes_colour_by_intensity() -> None:
    scans = [decode_display(LASER_SCAN_TYPE, cdr(laser_scan([1.0, 2.0, float("nan"), 3.0], [10, 20, 30, 40]),
                                                 LASER_SCAN_TYPE)) for _ in range(2)]
    assert isinstance(scans[0], LaserScan) and len(scans[0]) == 3
    scans = [LaserScan(**{**vars(s), "frame_id": "sensor"}) for s in scans]
    track = plan_one(topic(scans, [1.0, 1.5], "/scan", LASER_SCAN_TYPE), color_map="rainbow",
                     color_percentiles=(0.0, 100.0))
    at = [transform_points(T_world("sensor", s.stamp_ns), s.points) for s in scans]  # header stamp 3 s + 5 ns
    np.testing.assert_allclose(track.geometry.points, np.concatenate(at), atol=1e-5)
    expected = srgb_to_linear([rviz_rainbow(x) for x in (0.0, 1 / 3, 1.0)])
    np.testing.assert_allclose(track.geometry.colors[:3, :3], expected, atol=RAMP_ATOL)


def test_a_point_cloud2_from_cdr_bytes() -> None:
    xyz = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], np.float32)
    fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]
    msg = decode_display(POINT_CLOUD2_TYPE, cdr(point_cloud2(1, 3, fields, 12, 36, xyz.tobytes(), frame="base"),
                                                POINT_CLOUD2_TYPE))
    track = plan_one(topic([msg], [2.5]), seconds=8.0)
    T = T_world("base", 7 * S + 123)  # the builder's header stamp
    np.testing.assert_allclose(sorted_rows(track.geometry.points), sorted_rows(transform_points(T, xyz)), atol=1e-5)


def test_bad_input_is_refused_with_a_clear_error() -> None:
    with pytest.raises(ReplayError, match="color_mode 'rainbow'"):
        DisplayOptions(color_mode="rainbow")  # type: ignore[arg-type]
    with pytest.raises(ReplayError, match="decay_s=-1"):
        DisplayOptions(decay_s=-1)
    with pytest.raises(ReplayError, match=r"unknown option\(s\) \['size'\]"):
        DisplayOptions(topic_overrides={"/a": {"size": 1}})
    with pytest.raises(ReplayError, match="no display for message type 'std_msgs/msg/String'"):
        plan_displays([topic([], [], "/s", "std_msgs/msg/String")], [0], [1], "world")
    with pytest.raises(ReplayError, match="2 frame stamps but 1 frame numbers"):
        plan_displays([], [0, 1], [1], "world")
    with pytest.raises(ReplayError, match="2 log times for 1 messages"):
        DisplayMessages("/c", POINT_CLOUD2_TYPE, np.array([0, 1]), [cloud([[0, 0, 0]])])


def test_topic_overrides_apply_to_their_topic_only() -> None:
    stamps, numbers = frames(10, 2.0)
    options = DisplayOptions(point_size_m=0.02, topic_overrides={"/b": {"point_size_m": 0.1, "decay_s": 0.3}})
    a, b = plan_displays([topic([cloud([[0, 0, 0]], frame="world")], [0.0], "/a"),
                          topic([cloud([[0, 0, 0]], frame="world")], [0.0], "/b")],
                         stamps, numbers, "world", None, 0, options)
    assert a.geometry.radius_m == pytest.approx(0.01) and b.geometry.radius_m == pytest.approx(0.05)
    assert a.geometry.end_frame.tolist() == [SHOWN_FOREVER] and b.geometry.end_frame.tolist() == [4]
