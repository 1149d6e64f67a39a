"""World displays in ``plan_scene`` (pure): read in the same pass as everything else, thinned while reading exactly
as the planners would thin them, one track per display topic in the scene plan, topic selection."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_messages import STORE
from support.display_session import (
    DISPLAY_TOPICS,
    T0,
    S,
    cdr,
    cloud,
    display_message,
    tf_message,
    write_display_session,
)

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays import DisplayOptions, plan_displays
from apollo_blender_core.planning.scene_plan import DISPLAY_KINDS, display_reading, plan_scene
from apollo_blender_core.session import SessionWriter, read_session
from apollo_blender_core.session.display_reading import DisplayLimits, DisplayReading

UNLIMITED = DisplayLimits(max_points_per_message=10**9, max_points_per_topic=10**12, max_versions=10**6)


def write_topic(path: Path, topic: str, msgtype: str, messages: list[tuple[int, Any]]) -> Path:
    """A session of one display topic (``(log ns, message)`` pairs) with ``lidar`` and ``camera_optical`` fixed
    in ``odom``."""
    with SessionWriter(path) as writer:
        static = writer.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", qos={"durability": "transient_local"})
        writer.write(static, tf_message(T0, "odom", "lidar", (1.0, 0.0, 0.0)), T0)
        writer.write(static, tf_message(T0, "odom", "camera_optical", (0.0, 1.0, 0.0)), T0)
        channel = writer.add_topic(topic, msgtype, msgdef=STORE.generate_msgdef(msgtype, ros_version=2)[0])
        for ns, message in messages:
            writer.write(channel, cdr(message, msgtype), ns)
    return path


def clouds(count: int, points: int, rate_hz: float = 10.0) -> list[tuple[int, Any]]:
    times = [T0 + round(i * S / rate_hz) for i in range(count)]
    return [(t, cloud(t, points, 0.01 * i)) for i, t in enumerate(times)]


def reference_tracks(path: Path, options: DisplayOptions) -> Any:
    """The scene plan of ``path`` and the tracks planned from every message of it read in full (no thinning while
    reading) on the same frames."""
    plan = plan_scene(path, display_options=options, camera="none", look="none")
    session = read_session(path, displays=DisplayReading(limits=UNLIMITED))
    tracks = plan_displays(list(session.displays.values()), plan.replay.stamps_ns, plan.replay.frame_numbers,
                           plan.replay.fixed_frame, session.tf.lookup_many, session.header_to_log_ns, options)
    return plan, tracks


def test_reading_limits_default_to_the_display_options() -> None:
    reading = display_reading(DisplayOptions(), None)
    assert reading is not None and reading.limits == DisplayLimits()
    overrides = DisplayOptions(voxel_size_m=0.1, topic_overrides={"/a": {"time_stride_s": 2.0}})
    reading = display_reading(overrides, ["/a"])
    assert reading is not None and reading.limits.voxels and reading.topics == {"/a"}
    assert reading.topic_limits["/a"].time_stride_s == 2.0
    assert display_reading(DisplayOptions(), []) is None  # --displays none reads nothing


def test_plan_scene_has_one_track_per_display_topic(tmp_path: Path) -> None:
    session = write_display_session(tmp_path / "run.mcap", malformed=3)
    plan = plan_scene(session, cache_dir=tmp_path / "cache", camera="none", look="none")
    assert [t.topic for t in plan.displays] == [*sorted(DISPLAY_TOPICS), "trail/base_link"]  # the base drives 1 m
    assert {t.topic: t.kind for t in plan.displays} == {t: DISPLAY_KINDS[m] for t, m in DISPLAY_TOPICS.items()} | {
        "trail/base_link": "trail"}
    assert all(t.counts.kept == 3 and t.counts.skipped_unresolved == 0 for t in plan.displays if t.kind != "trail")
    assert "displays" in plan.timings_s
    assert sum("/points: 3 of 6 sensor_msgs/msg/PointCloud2 message(s) read are skipped, not shown (first: "
               "malformed" in p for p in plan.problems) == 1
    points = next(t for t in plan.displays if t.topic == "/points")
    assert (points.counts.received, points.counts.skipped_invalid, points.counts.kept) == (6, 3, 3)
    plan = plan_scene(session, cache_dir=tmp_path / "cache", camera="none", look="none", display_topics=["/scan"])
    assert [t.topic for t in plan.displays] == ["/scan"]
    assert plan_scene(session, cache_dir=tmp_path / "cache", camera="none", look="none",
                      display_topics=[]).displays == []
    with pytest.raises(ReplayError, match=r"--displays /nope: not a display topic of run\.mcap"):
        plan_scene(session, cache_dir=tmp_path / "cache", display_topics=["/nope"])


def test_capping_points_while_reading_gives_the_planners_points(tmp_path: Path) -> None:
    path = write_topic(tmp_path / "c.mcap", "/points", "sensor_msgs/msg/PointCloud2", clouds(12, 500))
    options = DisplayOptions(max_points_per_message=77)
    plan, reference = reference_tracks(path, options)
    (track,) = plan.displays
    assert track.counts.points_kept == 12 * 77
    for name in ("points", "colors", "counts", "start_frame", "end_frame", "log_times_ns"):
        np.testing.assert_array_equal(getattr(track.geometry, name), getattr(reference[0].geometry, name))
    read = read_session(path, displays=display_reading(options, None)).displays["/points"]
    assert [len(m.points) for m in read.messages] == [77] * 12 and read.received == 12


def test_the_points_budget_thins_messages_while_reading(tmp_path: Path) -> None:
    path = write_topic(tmp_path / "b.mcap", "/points", "sensor_msgs/msg/PointCloud2", clouds(40, 100))
    options = DisplayOptions(max_points_per_topic=1000)
    session = read_session(path, displays=display_reading(options, None))
    read = session.displays["/points"]
    # 40 x 100 points projected from the first message: 1 in ceil(4000 / 900) = 5 is kept
    np.testing.assert_array_equal(read.log_times_ns, [t for t, _ in clouds(40, 100)][::5])
    assert any("1 message in 5 is kept while reading (8 of 40)" in p for p in session.problems)
    plan = plan_scene(path, display_options=options, camera="none", look="none")
    assert plan.displays[0].counts.points_kept == 800  # within the budget: the planner drops nothing more


def test_the_time_stride_while_reading_keeps_the_planners_messages(tmp_path: Path) -> None:
    path = write_topic(tmp_path / "s.mcap", "/points", "sensor_msgs/msg/PointCloud2", clouds(30, 20))
    options = DisplayOptions(time_stride_s=0.25)
    plan, reference = reference_tracks(path, options)
    np.testing.assert_array_equal(plan.displays[0].geometry.log_times_ns, reference[0].geometry.log_times_ns)
    read = read_session(path, displays=display_reading(options, None)).displays["/points"]
    assert len(read.messages) == len(reference[0].geometry.log_times_ns) == 12  # 0, 0.3, 0.5, 0.8, 1.0, ... s


def test_images_are_thinned_to_twice_the_versions_evenly(tmp_path: Path) -> None:
    times = [T0 + i * S // 10 for i in range(40)]
    messages = [(t, display_message("/camera/image_raw", t, i % 3)) for i, t in enumerate(times)]
    path = write_topic(tmp_path / "i.mcap", "/camera/image_raw", "sensor_msgs/msg/Image", messages)
    options = DisplayOptions(max_versions=4)
    read = read_session(path, displays=display_reading(options, None)).displays["/camera/image_raw"]
    assert 4 <= len(read.messages) <= 8
    np.testing.assert_array_equal(read.log_times_ns, times[::8])  # every k-th, k doubling: 40 -> 5 of them


def test_first_only_decodes_one_message_and_counts_them_all(tmp_path: Path) -> None:
    messages = clouds(5, 30)
    path = write_topic(tmp_path / "f.mcap", "/points", "sensor_msgs/msg/PointCloud2", messages)
    read = read_session(path, displays=DisplayReading(first_only=True)).displays["/points"]
    assert len(read.messages) == 1 and read.received == 5
    assert read.size_bytes == sum(len(cdr(m, "sensor_msgs/msg/PointCloud2")) for _, m in messages)
    assert read_session(path).displays == {}  # a plain read keeps no display topic


def test_a_topic_limit_overrides_the_default(tmp_path: Path) -> None:
    path = write_topic(tmp_path / "o.mcap", "/points", "sensor_msgs/msg/PointCloud2", clouds(4, 50))
    reading = DisplayReading(topic_limits={"/points": dataclasses.replace(DisplayLimits(), max_points_per_message=7)})
    read = read_session(path, displays=reading).displays["/points"]
    assert [len(m.points) for m in read.messages] == [7] * 4
