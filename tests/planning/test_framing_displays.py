"""What the automatic camera fits of the world displays (pure): the planned geometry shown on the sampled frames is
enclosed, strays far from a cloud are not, and the number of points does not grow with the number of messages."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_session import write_display_session

from apollo_blender_core.planning.displays import ArrowSet, DisplayCounts, DisplayTrack, PointSet
from apollo_blender_core.planning.displays.maps import MapGeometry, TexturedPlane, grid_corners
from apollo_blender_core.planning.framing import (
    FRAMING_SAMPLES,
    MAP_GROUND_GAP_M,
    STRAY_GAP_M,
    display_points,
    ground_under_maps,
    plan_framing,
    sample_frame_indices,
    stray_mask,
)
from apollo_blender_core.planning.scene_plan import plan_scene


def track(geometry: Any, kind: str = "points") -> DisplayTrack:
    return DisplayTrack("/topic", "", kind, geometry, DisplayCounts())


def clouds(per_message: list[np.ndarray], radius: float = 0.0) -> PointSet:
    """One message per array, message ``i`` shown on frame ``i + 1`` only."""
    counts = np.array([len(p) for p in per_message], np.int64)
    frames = np.arange(1, len(per_message) + 1, dtype=np.int32)
    return PointSet(np.concatenate(per_message).astype(np.float32), np.ones((int(counts.sum()), 4), np.float32),
                    counts, frames, frames + 1, np.zeros(len(per_message), np.int64), radius)


def box(points: np.ndarray) -> np.ndarray:
    return np.stack([points.min(axis=0), points.max(axis=0)])


def inside(points: np.ndarray, bounds: np.ndarray, tolerance: float = 1e-5) -> bool:
    return bool(np.all(points >= bounds[0] - tolerance) and np.all(points <= bounds[1] + tolerance))


@pytest.fixture(scope="module")
def scene_plans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = write_display_session(tmp_path_factory.mktemp("framing") / "displays.mcap")
    return {camera: plan_scene(path, camera=camera, look="none") for camera in ("auto", "robot")}


def test_framing_encloses_the_map_clouds_and_paths_shown(scene_plans: dict[str, Any]) -> None:
    plan = scene_plans["auto"]
    framed = box(plan.framing.points)
    sampled = plan.framing.frame_numbers
    by_topic = {t.topic: t.geometry for t in plan.displays}
    corners = np.concatenate([v.corners_world for v in by_topic["/map"].versions
                              if np.any((v.start_frame <= sampled) & (sampled < v.end_frame))])
    assert inside(corners, framed)
    for topic in ("/points", "/scan", "/plan", "/footprint"):
        geometry = by_topic[topic]
        start, end = np.repeat(geometry.start_frame, geometry.counts), np.repeat(geometry.end_frame, geometry.counts)
        shown = np.array([np.any((s <= sampled) & (sampled < e)) for s, e in zip(start, end, strict=True)])
        assert shown.any(), topic
        assert inside(np.asarray(geometry.points, np.float64)[shown], framed), topic
    robot_only = scene_plans["robot"].framing
    assert inside(robot_only.points, framed)
    assert not inside(corners, box(robot_only.points))  # the robot alone does not reach the map's corners


def test_robot_camera_frames_the_robots_and_markers_only(scene_plans: dict[str, Any]) -> None:
    plan = scene_plans["robot"]
    alone = plan_framing(plan.replay, plan.chains, plan.resources)
    np.testing.assert_array_equal(plan.framing.points, alone.points)
    assert len(scene_plans["auto"].framing.points) > len(alone.points)
    # the lights and ground fit the robots and markers whatever the camera frames
    np.testing.assert_array_equal(scene_plans["auto"].framing.start_points, alone.start_points)


def test_a_far_stray_point_does_not_stretch_a_cloud() -> None:
    rng = np.random.default_rng(4)
    dense = rng.uniform(-1.0, 1.0, (2000, 3))
    stray = np.vstack([dense, [[100.0, 0.0, 0.0]]])
    framed = box(display_points([track(clouds([stray], radius=0.05))], [1]))
    assert framed[1, 0] < 1.3  # the 98 % box widened by a tenth of its size, not 100 m
    assert inside(dense, framed)  # every point of the dense cloud still framed
    exact = box(dense) + np.array([[-0.05], [0.05]])  # where no stray is, the cloud's own bounds
    np.testing.assert_allclose(framed[0], exact[0], atol=1e-6)
    np.testing.assert_allclose(framed[1, 1:], exact[1, 1:], atol=1e-6)


def test_small_clouds_are_framed_whole() -> None:
    points = np.array([[0.0, 0.0, 0.0], [3.0, 1.0, 0.5], [1.0, -2.0, 0.2]])
    framed = box(display_points([track(clouds([points]))], [1]))
    np.testing.assert_allclose(framed, box(points), atol=1e-6)


@pytest.mark.parametrize("messages", [200, 20_000])
def test_points_returned_do_not_grow_with_the_messages(messages: int) -> None:
    """Every message differs and shows on its own frame: 8 corners per sampled frame, however many messages."""
    rng = np.random.default_rng(messages)
    cloud = clouds([rng.normal(i, 1.0, (30, 3)) for i in range(messages)])
    frames = sample_frame_indices(messages) + 1
    assert len(display_points([track(cloud)], frames)) == 8 * FRAMING_SAMPLES


def test_a_map_frames_the_corners_of_the_versions_shown() -> None:
    versions = tuple(TexturedPlane(grid_corners(np.eye(4) + np.eye(4, k=3) * shift, (20.0, 10.0)),
                                   np.zeros((2, 2, 4), np.uint8), start, end)
                     for shift, start, end in ((0.0, 1, 50), (100.0, 50, 60), (0.0, 60, 2**31 - 1)))
    geometry = MapGeometry(versions, "map")
    static = display_points([track(geometry, "map")], [1, 30, 70, 90])
    assert len(static) == 4  # one flat box, seen on every sampled frame: the map's four corners
    np.testing.assert_allclose(box(static), [[0.0, 0.0, 0.0], [20.0, 10.0, 0.0]])
    moved = box(display_points([track(geometry, "map")], [1, 55]))
    np.testing.assert_allclose(moved, [[0.0, 0.0, 0.0], [120.0, 10.0, 0.0]])


def test_an_odometry_trail_frames_every_arrow_shown() -> None:
    """Odometry: one message per arrow, the last 10 kept on screen; each sampled frame frames the arrows it shows."""
    n = 300
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.arange(n) * 0.5
    start = np.arange(1, n + 1, dtype=np.int32)
    arrows = ArrowSet(T, np.ones(n, np.int64), np.ones((n, 4), np.float32), start, start + 10,
                      np.zeros(n, np.int64), 1.0, 0.05, 0.3, 0.1)
    frames = np.array([5, 150, 300])
    framed = box(display_points([track(arrows, "arrows")], frames))
    shown = np.any((start[:, None] <= frames) & (frames < start[:, None] + 10), axis=1)
    assert inside(T[shown, :3, 3], framed) and inside(arrows.tips()[shown], framed)
    np.testing.assert_allclose(framed[:, 0], [0.0 - 0.1, 299 * 0.5 + 1.3 + 0.1])
    middle = box(display_points([track(arrows, "arrows")], [150]))  # arrows 141..150 only
    np.testing.assert_allclose(middle[:, 0], [140 * 0.5 - 0.1, 149 * 0.5 + 1.3 + 0.1])


def test_no_displays_and_no_frames_frame_nothing() -> None:
    assert display_points([], [1, 2]).shape == (0, 3)
    assert display_points([track(clouds([np.zeros((3, 3))]))], []).shape == (0, 3)
    assert display_points([track(None)], [1]).shape == (0, 3)


def test_the_ground_goes_under_a_map_at_or_below_it_and_stays_above_it_otherwise() -> None:
    def map_at(z: float) -> DisplayTrack:
        T = np.eye(4)
        T[2, 3] = z
        return track(MapGeometry((TexturedPlane(grid_corners(T, (4.0, 3.0)), np.zeros((2, 2, 4), np.uint8), 1, 9),),
                                 "map"), "map")

    assert ground_under_maps(0.0, [map_at(0.0)]) == pytest.approx(-MAP_GROUND_GAP_M)
    assert ground_under_maps(0.0, [map_at(0.3), map_at(-0.02)]) == pytest.approx(-0.02 - MAP_GROUND_GAP_M)
    assert ground_under_maps(0.0, [map_at(0.5)]) == 0.0  # a map above the ground leaves it where it is
    assert ground_under_maps(None, [map_at(0.0)]) is None  # no ground asked for, none made
    assert ground_under_maps(0.2, [track(clouds([np.zeros((3, 3))]))]) == 0.2  # only maps move it
    assert ground_under_maps(0.0, [map_at(-0.02), map_at(-1e6)]) == pytest.approx(-0.02 - MAP_GROUND_GAP_M)


def test_a_replayed_map_is_never_under_the_ground(scene_plans: dict[str, Any]) -> None:
    plan = scene_plans["auto"]
    lowest = min(float(v.corners_world[:, 2].min()) for t in plan.displays if t.kind == "map"
                 for v in t.geometry.versions)
    assert plan.ground_z is not None and plan.ground_z < lowest


def arrow_trail(x: np.ndarray) -> ArrowSet:
    """One arrow per x, all shown on frame 1."""
    n = len(x)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = x
    return ArrowSet(T, np.ones(n, np.int64), np.ones((n, 4), np.float32), np.ones(n, np.int32),
                    np.full(n, 2, np.int32), np.zeros(n, np.int64), 1.0, 0.05, 0.3, 0.1)


def test_one_wild_pose_among_many_does_not_move_the_framing() -> None:
    x = np.r_[np.linspace(0.0, 5.0, 200), 3e6]
    framed = box(display_points([track(arrow_trail(x), "arrows")], [1]))
    assert framed[1, 0] < 10.0 and framed[0, 0] < 0.0  # the 200 poses, not the one 3000 km away
    whole = box(display_points([track(arrow_trail(x[:-1]), "arrows")], [1]))
    np.testing.assert_allclose(framed, whole)


def test_a_trail_that_drives_far_after_waiting_is_framed_whole() -> None:
    x = np.r_[np.zeros(5000), np.linspace(0.0, 2500.0, 40)]  # waits, then drives 2.5 km: no gap wider than 1 km
    framed = box(display_points([track(arrow_trail(x), "arrows")], [1]))
    assert framed[1, 0] > 2500.0


def test_one_wild_point_among_millions_does_not_move_a_cloud() -> None:
    rng = np.random.default_rng(9)
    dense = rng.uniform(-2.0, 2.0, (1_000_000, 3))
    dense[123_456] = [5e7, -5e7, 5e7]
    framed = box(display_points([track(clouds([dense]))], [1]))
    assert np.all(np.abs(framed) < 3.0)


def test_stray_mask_leaves_out_the_few_past_a_wide_gap_only() -> None:
    near = np.random.default_rng(2).normal(0.0, 1.0, (300, 3))
    wild = np.vstack([near, [[0.0, 2e5, 0.0]], [[np.nan, 0.0, 0.0]]])
    keep = stray_mask(wild)
    assert keep[:300].all() and not keep[300] and not keep[301]
    two_sites = np.vstack([near, near + np.array([STRAY_GAP_M * 5, 0.0, 0.0])])  # half and half: neither is a stray
    assert stray_mask(two_sites).all()
    few = np.array([[0.0, 0, 0], [0.1, 0, 0], [3e5, 0, 0]])
    assert stray_mask(few).tolist() == [True, True, False]
    corners = np.vstack([near, np.full((8, 3), 4e5)])  # a far box's 8 corners among the rest
    assert stray_mask(corners, least=8)[:300].all() and not stray_mask(corners, least=8)[300:].any()
    assert stray_mask(corners, least=1).all()  # 8 corners are more than 1 % of 308 points
