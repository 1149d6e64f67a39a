"""The live view's displays follow replay's display rule (pure: DisplayMirror, no rclpy): a message that cannot be
shown is skipped and counted, the view keeps everything else, one warning per topic names the first reason."""

from __future__ import annotations

import copy

import numpy as np
from support.display_messages import cdr
from support.display_session import display_message

from apollo_blender_core.live.display_mirror import DisplayMirror

GOAL = "geometry_msgs/msg/PoseStamped"
SCAN = "sensor_msgs/msg/LaserScan"


def identity(target: str, source: str) -> np.ndarray:
    return np.eye(4)


def test_a_message_that_cannot_be_shown_is_skipped_and_the_rest_is_shown() -> None:
    reports: list[str] = []
    mirror = DisplayMirror(report=reports.append)
    good = display_message("/goal", 0, 0)
    bad = copy.deepcopy(good)
    bad.pose.position.x = float("nan")
    zero = copy.deepcopy(good)
    zero.pose.orientation.w = 0.0
    mirror.feed("/goal", GOAL, [cdr(good, GOAL)], now_ns=1)
    mirror.feed("/scan", SCAN, [cdr(display_message("/scan", 0, 0), SCAN)], now_ns=1)
    mirror.update(1, identity, "odom")
    before = mirror.tracks["/goal"].geometry.T_world_arrow.copy()
    mirror.feed("/goal", GOAL, [cdr(bad, GOAL)], now_ns=2)
    mirror.feed("/goal", GOAL, [cdr(zero, GOAL)], now_ns=3)
    mirror.update(3, identity, "odom")
    assert mirror.skipped == {"/goal": 2}
    np.testing.assert_array_equal(mirror.tracks["/goal"].geometry.T_world_arrow, before)  # still the good pose
    assert np.isfinite(mirror.tracks["/goal"].geometry.T_world_arrow).all()
    assert len(mirror.tracks["/scan"].geometry.points) == 20
    assert reports == [f"warning: display /goal: a {GOAL} message is skipped, not shown (position (nan, 0.2, 0) is "
                       "not finite); later ones that cannot be shown are skipped and counted without a word"]
    assert mirror.skipped_lines() == [f"/goal: 2 of 3 {GOAL} message(s) read are skipped, not shown (first: position "
                                      "(nan, 0.2, 0) is not finite)"]


def test_live_tracks_count_what_each_topic_received_shows_and_skipped_as_replay_does() -> None:
    mirror = DisplayMirror()
    good = display_message("/goal", 0, 0)
    bad = copy.deepcopy(good)
    bad.pose.position.y = float("inf")
    mirror.feed("/goal", GOAL, [cdr(good, GOAL)] * 3, now_ns=1)  # only the newest of a step is decoded
    mirror.update(1, identity, "odom")
    c = mirror.tracks["/goal"].counts
    assert (c.received, c.skipped_invalid, c.kept) == (3, 0, 1)
    mirror.feed("/goal", GOAL, [cdr(bad, GOAL)], now_ns=2)
    mirror.update(2, identity, "odom")
    mirror.feed("/goal", GOAL, [cdr(good, GOAL), cdr(bad, GOAL)], now_ns=3)
    mirror.update(3, identity, "odom")
    c = mirror.tracks["/goal"].counts
    assert (c.received, c.skipped_invalid, c.kept) == (6, 2, 1)
    mirror.update(4, identity, "odom", camera=None)  # nothing new: the counts stand
    assert mirror.tracks["/goal"].counts == c


def test_a_near_unit_quaternion_is_normalised_and_said_once() -> None:
    reports: list[str] = []
    mirror = DisplayMirror(report=reports.append)
    near = display_message("/goal", 0, 0)
    near.pose.orientation.w = 0.97
    mirror.feed("/goal", GOAL, [cdr(near, GOAL)] * 3, now_ns=1)
    mirror.update(1, identity, "odom")
    R = mirror.tracks["/goal"].geometry.T_world_arrow[0, :3, :3]
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    assert reports == ["warning: display /goal: orientation (0, 0, 0, 0.97) of norm 0.97 is normalised (as RViz "
                       "does)"]


def test_a_scan_s_colour_range_is_held_from_message_to_message_and_only_widens() -> None:
    from support.display_messages import laser_scan

    mirror = DisplayMirror()

    def colour_of_1_5_m(ranges: list[float], now_ns: int) -> tuple[np.ndarray, tuple[float, float]]:
        mirror.feed("/scan", SCAN, [cdr(laser_scan([*ranges, 1.5], []), SCAN)], now_ns=now_ns)
        mirror.update(now_ns, identity, "odom")
        g = mirror.tracks["/scan"].geometry
        return g.colors[-1], (g.color_scales[0].low, g.color_scales[0].high)

    first, held = colour_of_1_5_m(list(np.linspace(1.0, 2.0, 50)), 1)
    narrow, held_narrow = colour_of_1_5_m(list(np.linspace(1.4, 1.6, 50)), 2)  # alone: 1.5 m would be mid-map
    np.testing.assert_array_equal(narrow, first)
    assert held_narrow == held
    wide, held_wide = colour_of_1_5_m(list(np.linspace(1.0, 5.0, 50)), 3)
    assert held_wide[0] == held[0] and held_wide[1] > 4.5 and not np.allclose(wide, first)
