"""Paths, polygons, poses, pose arrays and odometry: world geometry against a point-by-point TF reference at the
header stamp, replacement, closing edges, RViz's arrow proportions and the odometry trail (keep, tolerances)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from support.display_scenes import S, T_world, frames, moving_lookup, transform_points

from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays
from apollo_blender_core.session.decode.poses import (
    ODOMETRY_TYPE,
    PATH_TYPE,
    POLYGON_STAMPED_TYPE,
    POSE_ARRAY_TYPE,
    POSE_STAMPED_TYPE,
    Odometry,
    Path,
    Polygon,
    PoseArray,
    PoseStamped,
)

RNG = np.random.default_rng(5)
IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])


def plan(msgtype: str, messages: list[Any], log_times_s: list[float], seconds: float = 4.0, **kw: Any) -> Any:
    stamps, numbers = frames(10, seconds)
    topic = DisplayMessages("/t", msgtype, np.array([round(t * S) for t in log_times_s], np.int64), messages)
    (track,) = plan_displays([topic], stamps, numbers, "world", moving_lookup, 0, DisplayOptions(**kw))
    return track


def yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def test_paths_are_posed_at_their_header_stamp_and_replace_each_other() -> None:
    paths = []
    for k in range(3):
        positions = RNG.uniform(-2, 2, (5 + k, 3))
        paths.append(Path("base", round((0.5 + k) * S), positions, np.tile(IDENTITY_Q, (5 + k, 1)),
                          np.zeros(5 + k, np.int64)))
    track = plan(PATH_TYPE, paths, [1.0, 2.0, 3.0])  # logged 0.5 s after their stamps
    g = track.geometry
    assert track.kind == "lines" and not g.closed and g.counts.tolist() == [5, 6, 7]
    expected = np.concatenate([transform_points(T_world("base", p.stamp_ns), p.positions) for p in paths])
    np.testing.assert_allclose(g.points, expected, atol=1e-5)
    wrong = np.concatenate([transform_points(T_world("base", round(t * S)), p.positions)
                            for p, t in zip(paths, [1, 2, 3], strict=True)])
    assert np.abs(wrong - expected).max() > 0.3
    assert g.start_frame.tolist() == [11, 21, 31] and g.end_frame[:2].tolist() == [21, 31]
    assert g.edges().tolist()[:4] == [[0, 1], [1, 2], [2, 3], [3, 4]] and len(g.edges()) == 4 + 5 + 6
    np.testing.assert_allclose(g.radius_m, 0.015)


def test_polygons_are_closed_and_an_empty_path_clears_the_last() -> None:
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    g = plan(POLYGON_STAMPED_TYPE, [Polygon("world", 0, square)], [0.0]).geometry
    assert g.closed and g.edges().tolist() == [[0, 1], [1, 2], [2, 3], [3, 0]]
    np.testing.assert_allclose(g.points, square, atol=1e-7)
    full = Path("world", 0, square, np.tile(IDENTITY_Q, (4, 1)), np.zeros(4, np.int64))
    empty = Path("world", 0, np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, np.int64))
    g = plan(PATH_TYPE, [full, empty], [0.0, 1.0]).geometry
    assert g.counts.tolist() == [4, 0] and g.end_frame[0] == g.start_frame[1] == 11


def test_pose_arrows_point_along_x_with_rviz_pose_proportions() -> None:
    poses = [PoseStamped("sensor", round(t * S) - S // 2, RNG.uniform(-1, 1, 3), q / np.linalg.norm(q))
             for t, q in ((1.0, RNG.normal(size=4)), (2.0, RNG.normal(size=4)))]
    track = plan(POSE_STAMPED_TYPE, poses, [1.0, 2.0])
    g = track.geometry
    assert track.kind == "arrows" and g.counts.tolist() == [1, 1]
    assert (g.shaft_length_m, g.shaft_radius_m, g.head_length_m, g.head_radius_m) == (1.0, 0.05, 0.3, 0.1)
    for k, pose in enumerate(poses):
        x, y, z, w = pose.orientation
        x_axis = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)])  # R @ (1, 0, 0)
        T = T_world("sensor", pose.stamp_ns)
        expected_tip = transform_points(T, [pose.position + 1.3 * x_axis])[0]
        np.testing.assert_allclose(g.tips()[k], expected_tip, atol=1e-9)
        np.testing.assert_allclose(g.T_world_arrow[k, :3, 3], transform_points(T, [pose.position])[0], atol=1e-9)
    assert g.start_frame.tolist() == [11, 21] and g.end_frame[0] == 21
    scaled = plan(POSE_STAMPED_TYPE, poses, [1.0, 2.0], arrow_scale=0.5, flat_color=(0.0, 0.0, 1.0)).geometry
    assert scaled.length_m == 0.65 and scaled.colors[0].tolist() == [0.0, 0.0, 1.0, 1.0]


def test_pose_arrays_give_one_arrow_per_pose() -> None:
    positions = RNG.uniform(-1, 1, (6, 3))
    array = PoseArray("world", 0, positions, np.array([yaw_quaternion(a) for a in np.linspace(0, 3, 6)]))
    g = plan(POSE_ARRAY_TYPE, [array], [0.5]).geometry
    assert g.counts.tolist() == [6]
    tips = positions + 1.3 * np.stack([np.cos(np.linspace(0, 3, 6)), np.sin(np.linspace(0, 3, 6)),
                                       np.zeros(6)], axis=1)
    np.testing.assert_allclose(g.tips(), tips, atol=1e-9)


def odometry(t_s: float, x: float, yaw: float = 0.0) -> Odometry:
    zeros = np.zeros((6, 6))
    return Odometry("world", round(t_s * S), "base", np.array([x, 0.0, 0.0]), yaw_quaternion(yaw), zeros,
                    np.zeros(3), np.zeros(3), zeros)


def test_odometry_keeps_a_trail_of_arrows_with_rviz_tolerances() -> None:
    # 0.06 m steps: only every second message moves 0.1 m past the last arrow; message 5 turns 0.2 rad in place
    xs = [0.0, 0.06, 0.12, 0.18, 0.24, 0.24, 0.30, 0.36, 0.42, 0.48]
    yaws = [0.0] * 5 + [0.2] * 5
    messages = [odometry(0.1 * k, x, yaw) for k, (x, yaw) in enumerate(zip(xs, yaws, strict=True))]
    track = plan(ODOMETRY_TYPE, messages, [0.1 * k for k in range(10)], odometry_keep=3, odometry_spacing=0.0)
    g = track.geometry
    added = [0, 2, 4, 5, 7, 9]
    assert g.log_times_ns.tolist() == [round(0.1 * k * S) for k in added]
    np.testing.assert_allclose(g.T_world_arrow[:, 0, 3], [xs[k] for k in added], atol=1e-12)
    # each arrow is shown from its message's frame until the third newer arrow arrives
    assert g.start_frame.tolist() == [k + 1 for k in added]
    assert g.end_frame[:3].tolist() == [added[3] + 1, added[4] + 1, added[5] + 1]
    assert track.counts.kept == 6 and track.counts.skipped_stride == 4
    all_kept = plan(ODOMETRY_TYPE, messages, [0.1 * k for k in range(10)], odometry_keep=0,
                    odometry_position_tolerance_m=0.0, odometry_spacing=0.0).geometry
    assert all_kept.counts.size == 10 and set(all_kept.end_frame.tolist()) == {2**31 - 1}


def test_odometry_arrows_lie_at_least_one_arrow_length_apart() -> None:
    """30 messages 0.11 m apart along x: arrows of 0.65 m keep one message in six (RViz's rule alone: every one),
    and a turn in place adds no arrow on top of the last."""
    xs = [0.11 * k for k in range(30)] + [0.11 * 29]
    yaws = [0.0] * 30 + [1.0]
    messages = [odometry(0.1 * k, x, yaw) for k, (x, yaw) in enumerate(zip(xs, yaws, strict=True))]
    times = [0.1 * k for k in range(31)]
    spaced = plan(ODOMETRY_TYPE, messages, times, odometry_keep=0, arrow_scale=0.5).geometry
    positions = spaced.T_world_arrow[:, 0, 3]
    assert np.all(np.diff(positions) >= spaced.length_m - 1e-9)
    np.testing.assert_allclose(positions, [0.0, 0.66, 1.32, 1.98, 2.64], atol=1e-9)
    rviz = plan(ODOMETRY_TYPE, messages, times, odometry_keep=0, arrow_scale=0.5, odometry_spacing=0.0).geometry
    assert rviz.counts.size == 31
    wider = plan(ODOMETRY_TYPE, messages, times, odometry_keep=0, arrow_scale=0.5, odometry_spacing=2.0).geometry
    assert np.all(np.diff(wider.T_world_arrow[:, 0, 3]) >= 2 * wider.length_m - 1e-9)
