"""Trails: the path of a TF frame's or robot link's origin over the replay equals the frame's interpolated TF (or
forward-kinematics) positions on the replay frames; a moving mobile base gets one by default, a still one not."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_session import write_display_session
from support.drive_session import RADIUS, T0, S, write_drive, write_odometry_drive

from apollo_blender_core.model.colors import color_map_linear
from apollo_blender_core.planning.displays import SHOWN_FOREVER
from apollo_blender_core.planning.scene_plan import plan_scene
from apollo_blender_core.planning.trails import (
    MAX_TRAIL_POINTS,
    TRAIL_KIND,
    kept_positions,
    trail_frame,
    trail_length_m,
)
from apollo_blender_core.session import read_session


def trails_of(plan: Any) -> dict[str, Any]:
    return {trail_frame(t): t for t in plan.displays if t.kind == TRAIL_KIND}


def trail_points(track: Any, frame_start: int) -> tuple[np.ndarray, np.ndarray]:
    """The trail's kept positions and the replay frame index of each (the first, then each segment's later end)."""
    g = track.geometry
    ends = np.asarray(g.points, np.float64).reshape(-1, 2, 3)
    np.testing.assert_array_equal(ends[1:, 0], ends[:-1, 1])  # the segments join up
    points = np.concatenate([ends[:1, 0], ends[:, 1]])
    return points, np.concatenate([[0], np.asarray(g.start_frame, np.int64) - frame_start])


def test_a_trail_is_the_frames_tf_positions_on_the_replay_frames(tmp_path: Path) -> None:
    bag = write_drive(tmp_path / "drive.mcap")
    plan = plan_scene(bag, cache_dir=tmp_path / "cache", trails=["laser"])
    replay = plan.replay
    assert replay.fixed_frame == "map" and set(trails_of(plan)) == {"laser"}
    track = trails_of(plan)["laser"]
    points, index = trail_points(track, replay.options.frame_start)
    assert index[0] == 0 and index[-1] == replay.num_frames - 1 and np.all(np.diff(index) > 0)
    expected = read_session(bag).tf.lookup_many("map", "laser", replay.stamps_ns[index])[:, :3, 3]
    np.testing.assert_allclose(points, expected, atol=1e-6)  # float32 of the interpolated TF, metres
    # the laser sits 0.2 m ahead of base_link on the circle: its path is longer than the half circle
    assert trail_length_m(track) == pytest.approx(np.pi * (RADIUS + 0.2), rel=2e-3)
    g = track.geometry
    assert np.all(g.end_frame == SHOWN_FOREVER) and np.all(np.diff(g.start_frame) > 0)  # it grows over the replay
    np.testing.assert_allclose(g.colors[:, :3], color_map_linear("turbo", (np.asarray(g.start_frame) - 1) /
                                                                  (replay.num_frames - 1)), atol=1e-6)  # by time
    scans = {t.topic: t for t in plan.displays}["/scan"]
    assert scans.counts.kept == 40  # the last scan arrives 1 us after the replay's last frame (the last TF)


def test_the_moving_base_gets_a_trail_by_default_and_a_still_one_none(tmp_path: Path) -> None:
    moving = plan_scene(write_drive(tmp_path / "drive.mcap"), cache_dir=tmp_path / "cache")
    assert list(trails_of(moving)) == ["base_link"]
    assert list(trails_of(plan_scene(tmp_path / "drive.mcap", cache_dir=tmp_path / "cache", trails=[]))) == []
    still = plan_scene(write_drive(tmp_path / "still.mcap", moving=False), cache_dir=tmp_path / "cache")
    assert trails_of(still) == {}
    unknown = plan_scene(tmp_path / "drive.mcap", cache_dir=tmp_path / "cache", trails=["gripper"])
    assert trails_of(unknown) == {} and any("--trail gripper" in p and "base_link" in p for p in unknown.problems)


def test_a_robot_link_trail_follows_its_forward_kinematics(tmp_path: Path) -> None:
    session = write_display_session(tmp_path / "run.mcap")
    plan = plan_scene(session, cache_dir=tmp_path / "cache", trails=["upper", "base_link"])
    assert set(trails_of(plan)) == {"upper", "base_link"}
    motion = plan.replay.robots[0]
    links = [link.name for link in motion.robot.links]
    T_fixed_upper = motion.T_fixed_root @ motion.robot.fk(motion.q)[:, links.index("upper")]
    points, index = trail_points(trails_of(plan)["upper"], plan.replay.options.frame_start)
    np.testing.assert_allclose(points, T_fixed_upper[index, :3, 3], atol=1e-6)
    default = plan_scene(session, cache_dir=tmp_path / "cache")  # the robot's base drives 1 m in odom
    assert list(trails_of(default)) == ["base_link"]


def test_standing_still_adds_no_points_and_long_trails_stay_bounded() -> None:
    still = np.zeros((500, 3))
    assert kept_positions(still).tolist() == [0, 499]
    t = np.linspace(0, 1, 200_001)
    line = np.stack([t * 100, np.zeros_like(t), np.zeros_like(t)], axis=1)
    kept = kept_positions(line)
    assert kept[0] == 0 and kept[-1] == t.size - 1 and kept.size <= MAX_TRAIL_POINTS + 2
    assert np.diff(line[kept, 0]).min() >= 100 / MAX_TRAIL_POINTS - 1e-9


def test_without_tf_the_odometry_child_frame_gets_the_trail(tmp_path: Path) -> None:
    bag = write_odometry_drive(tmp_path / "odom.mcap")
    plan = plan_scene(bag, cache_dir=tmp_path / "cache")
    assert plan.replay.fixed_frame == "odom" and list(trails_of(plan)) == ["base_link"]
    points, index = trail_points(trails_of(plan)["base_link"], plan.replay.options.frame_start)
    # the odometry positions at their header stamps (0.05 s before logging), interpolated at the frames' times
    stamps = (plan.replay.stamps_ns[index] - T0 + S // 20) / S  # seconds since the first header stamp
    angle = np.pi * np.clip(stamps * 10, 0, 40) / 40
    expected = np.stack([RADIUS * np.cos(angle), RADIUS * np.sin(angle), np.zeros_like(angle)], axis=1)
    chord = 2 * RADIUS * np.sin(np.pi / 80)  # between two samples the path is the chord, not the arc
    assert np.linalg.norm(points - expected, axis=1).max() < RADIUS * (1 - np.cos(np.pi / 80)) + 1e-6
    assert trail_length_m(trails_of(plan)["base_link"]) == pytest.approx(40 * chord * (40 - 0.5) / 40, rel=2e-2)
