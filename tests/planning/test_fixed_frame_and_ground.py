"""Scenes without a robot or without TF: the fixed frame is the frame that shows most display and marker messages,
``info`` says which and what stays hidden, the automatic ground lies under the data and the camera looks down on
flat data."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_messages import STORE, T, cdr, header, pose

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.framing import (
    DEFAULT_AZIMUTH_DEG,
    DEFAULT_ELEVATION_DEG,
    FLAT_ELEVATION_DEG,
    MAP_GROUND_GAP_M,
    view_angles,
)
from apollo_blender_core.planning.replay_plan import choose_fixed_frame, hidden_display_topics
from apollo_blender_core.planning.scene_plan import plan_scene
from apollo_blender_core.session import SessionWriter
from apollo_blender_core.session.decode.tf import TFBuffer, TFSamples
from apollo_blender_core.session.display_reading import DisplayMessages

S = 1_000_000_000
T0 = 1_700_000_000 * S
AT = np.array([T0], np.int64)


def tf_tree(edges: list[tuple[str, str]]) -> TFBuffer:
    """Static edges (parent, child), identity poses."""
    n = len(edges)
    samples = TFSamples(np.full(n, T0, np.int64), np.full(n, T0, np.int64), [p for p, _ in edges],
                        [c for _, c in edges], np.zeros((n, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    return TFBuffer(static=samples)


def test_without_tf_the_frame_most_messages_use_is_fixed() -> None:
    choice = choose_fixed_frame(TFBuffer(), [], None, AT, {"odom": 3952.0, "gps": 10.0})
    assert choice.frame == "odom" and "no TF tree joins them" in choice.reason
    assert choose_fixed_frame(None, [], None, AT, {}).frame == "world"
    assert choose_fixed_frame(TFBuffer(), [], "/gps", AT, {"odom": 1.0}).frame == "gps"  # asked for: as asked


def test_a_tf_root_shows_the_messages_of_its_whole_tree() -> None:
    tf = tf_tree([("map", "base_link"), ("base_link", "laser"), ("earth", "utm")])
    # 100 scans in laser (under map) outweigh 60 fixes in utm and 50 clouds in a frame TF does not know
    choice = choose_fixed_frame(tf, [], None, AT, {"laser": 100.0, "utm": 60.0, "velodyne": 50.0})
    assert choice.frame == "map" and "TF root" in choice.reason
    assert choose_fixed_frame(tf, [], None, AT, {"laser": 10.0, "velodyne": 50.0}).frame == "velodyne"
    assert choose_fixed_frame(tf, [], None, AT, {}).frame == "map"  # the larger tree when nothing is shown
    # a robot keeps the root that reaches it, whatever the messages
    assert choose_fixed_frame(tf, ["base_link"], None, AT, {"velodyne": 1e6}).frame == "map"
    assert choose_fixed_frame(TFBuffer(), ["base"], None, AT, {"velodyne": 1e6}).frame == "base"
    with pytest.raises(ReplayError, match="not in the session's TF"):
        choose_fixed_frame(tf, [], "odom", AT, {})


def test_hidden_topics_say_why() -> None:
    tf = tf_tree([("map", "laser"), ("earth", "utm")])

    def topic(frame: str) -> DisplayMessages:
        return DisplayMessages("/t", "", AT, [type("M", (), {"frame_id": frame})()])

    displays = {"/scan": topic("/laser"), "/fix": topic("utm"), "/cloud": topic("velodyne"), "/map": topic("map"),
                "/none": topic("")}
    hidden = hidden_display_topics(displays, tf, "map")
    assert sorted(hidden) == ["/cloud", "/fix"]
    assert "'velodyne' is not in TF" in hidden["/cloud"] and "another TF tree (root 'earth')" in hidden["/fix"]
    assert "the log has no TF" in hidden_display_topics({"/c": topic("velodyne")}, TFBuffer(), "odom")["/c"]


def test_flat_data_is_seen_from_above_and_across_its_long_side() -> None:
    floor = np.array([[0, 0, 0], [27, 7, 0.3]], float)  # a 27 x 7 m floor plan
    azimuth, elevation = view_angles(floor, has_robot=False)
    assert elevation == FLAT_ELEVATION_DEG and -90 < azimuth < DEFAULT_AZIMUTH_DEG  # seen from -y, along x
    assert view_angles(floor[:, [1, 0, 2]], has_robot=False)[0] > DEFAULT_AZIMUTH_DEG  # long along y: from +x
    upright = np.array([[0, 0, 0], [1, 0.8, 1.2]], float)
    assert view_angles(upright, has_robot=False) == (DEFAULT_AZIMUTH_DEG, DEFAULT_ELEVATION_DEG)
    assert view_angles(floor, has_robot=True) == (DEFAULT_AZIMUTH_DEG, DEFAULT_ELEVATION_DEG)
    between = view_angles(np.array([[0, 0, 0], [10, 10, 3]], float), has_robot=False)[1]
    assert DEFAULT_ELEVATION_DEG < between < FLAT_ELEVATION_DEG


def cloud(ns: int, frame: str, xyz: np.ndarray) -> Any:
    fields = [T["sensor_msgs/msg/PointField"](name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
    return T["sensor_msgs/msg/PointCloud2"](
        header=header(ns // S, ns % S, frame), height=1, width=len(xyz), fields=fields, is_bigendian=False,
        point_step=12, row_step=12 * len(xyz), data=np.frombuffer(xyz.astype("<f4").tobytes(), np.uint8).copy(),
        is_dense=True)


def write_no_tf_bag(path: Path) -> Path:
    """No TF, no robot: 5 clouds of a table top (z 0.75..0.95) in ``lidar``, 2 poses in ``odom``."""
    rng = np.random.default_rng(3)
    with SessionWriter(path) as writer:
        points = writer.add_topic("/points", "sensor_msgs/msg/PointCloud2",
                                  msgdef=STORE.generate_msgdef("sensor_msgs/msg/PointCloud2", ros_version=2)[0])
        goal = writer.add_topic("/goal", "geometry_msgs/msg/PoseStamped",
                                msgdef=STORE.generate_msgdef("geometry_msgs/msg/PoseStamped", ros_version=2)[0])
        for k in range(5):
            t = T0 + k * S // 5
            xyz = rng.uniform([0.4, -0.3, 0.75], [0.7, 0.1, 0.95], (200, 3))
            writer.write(points, cdr(cloud(t, "lidar", xyz), "sensor_msgs/msg/PointCloud2"), t)
        for k in range(2):
            t = T0 + k * S // 2
            stamped = T["geometry_msgs/msg/PoseStamped"](header=header(t // S, t % S, "odom"),
                                                        pose=pose(np.array([k, 0, 0, 0, 0, 0, 1.0])))
            writer.write(goal, cdr(stamped, "geometry_msgs/msg/PoseStamped"), t)
    return path


def test_a_log_without_tf_is_drawn_in_its_display_frame_with_the_ground_under_it(tmp_path: Path) -> None:
    bag = write_no_tf_bag(tmp_path / "no_tf.mcap")
    plan = plan_scene(bag, cache_dir=tmp_path / "cache")
    assert plan.replay.fixed_frame == "lidar" and "no TF tree joins them" in plan.replay.fixed_frame_reason
    by_topic = {t.topic: t for t in plan.displays}
    assert by_topic["/points"].counts.kept == 5 and by_topic["/goal"].counts.kept == 0
    assert any("/goal" in p and "'odom'" in p for p in plan.problems)  # hidden, and said so
    points = np.asarray(by_topic["/points"].geometry.points)
    assert plan.ground_z is not None and plan.ground_z < points[:, 2].min()  # under the data, not at z = 0
    assert plan.ground_z > points[:, 2].min() - 0.02 - MAP_GROUND_GAP_M
    framing = plan.framing
    assert framing is not None
    lo, hi = framing.start_points.min(axis=0), framing.start_points.max(axis=0)
    assert np.all(lo[:2] <= points[:, :2].min(axis=0)) and np.all(hi[:2] >= points[:, :2].max(axis=0))  # footprint
    assert plan_scene(bag, cache_dir=tmp_path / "cache", ground_z=0.0).ground_z == 0.0  # as asked


def test_info_says_which_fixed_frame_and_what_stays_hidden(tmp_path: Path, capsys: Any) -> None:
    from apollo_blender_core.cli import main

    bag = write_no_tf_bag(tmp_path / "no_tf.mcap")
    assert main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "  fixed     lidar  (the frame most display and marker messages use; no TF tree joins them)" in out
    assert "    hidden  in fixed frame 'lidar': its frame 'odom' is not in TF (the log has no TF)" in out
    assert main(["info", str(bag), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["fixed_frame"]["frame"] == "lidar" and list(summary["hidden_displays"]) == ["/goal"]
