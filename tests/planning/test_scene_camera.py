"""The camera modes of a replayed scene (pure): ``frame`` frames the rendered frame, ``auto``/``all``/``robot`` the
whole replay, everything framed lies inside the picture's margin, and a still never shows its robot as a speck."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from support.display_session import write_display_session

from apollo_blender_core.planning.displays import DisplayCounts, DisplayOptions, DisplayTrack, PointSet
from apollo_blender_core.planning.framing import display_boxes, link_bounds, plan_framing, robot_points
from apollo_blender_core.planning.picture import FRAME_MARGIN, PictureCamera
from apollo_blender_core.planning.scene_camera import (
    NEIGHBOURHOOD_DIAGONALS,
    ROBOT_MIN_SHARE,
    framed_indices,
    picture_share,
    plan_scene_camera,
)
from apollo_blender_core.planning.scene_plan import plan_scene


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Any:
    return write_display_session(tmp_path_factory.mktemp("camera") / "displays.mcap")


@pytest.fixture(scope="module")
def plans(session: Any) -> dict[str, Any]:
    return {camera: plan_scene(session, camera=camera, look="none", still=True, frames=frames)
            for camera, frames in (("auto", None), ("all", None), ("frame", "1"), ("instant", "1"), ("robot", None))}


def inside_margin(picture: PictureCamera, points: np.ndarray, margin: float = FRAME_MARGIN) -> float:
    """The largest distance from the picture's centre of ``points``, 1 = the margin's edge."""
    half = np.array(picture.resolution, np.float64) / 2
    return float(np.max(np.abs(picture.pixels(points) - half) / (half * (1 - 2 * margin))))


def test_frame_frames_the_rendered_frame_and_auto_the_whole_replay(plans: dict[str, Any]) -> None:
    auto, frame = plans["auto"], plans["frame"]
    assert frame.framing.frame_numbers.tolist() == [1]
    assert len(auto.framing.frame_numbers) > 1
    np.testing.assert_array_equal(plans["instant"].framing.points, frame.framing.points)
    # the first frame shows less than the whole replay: a closer camera
    assert frame.picture.placement.distance < auto.picture.placement.distance
    boxes = display_boxes(frame.displays, [1])
    corners = np.concatenate([np.stack(np.meshgrid(*b.T, indexing="ij"), -1).reshape(-1, 3) for b in boxes.values()])
    assert inside_margin(frame.picture, corners) <= 1 + 1e-6


def test_frame_without_a_still_frames_the_last_frame_and_a_video_every_frame() -> None:
    assert framed_indices("frame", 100, None, 1, video=False).tolist() == [99]
    assert framed_indices("frame", 100, None, 1, video=True) is None
    assert framed_indices("frame", 100, (11, 13), 1, video=True).tolist() == [10, 11, 12]
    assert framed_indices("auto", 100, (11, 13), 1, video=False) is None


@pytest.mark.parametrize("camera", ["auto", "all", "frame", "robot"])
def test_everything_framed_lies_inside_the_margin_and_fills_it(plans: dict[str, Any], camera: str) -> None:
    plan = plans[camera]
    extent = inside_margin(plan.picture, plan.framing.points)
    assert 0.999 < extent <= 1 + 1e-6  # inside, and touching the margin on the tightest side
    assert np.all(plan.picture.depths(plan.framing.points) > 0)


def test_the_robot_feet_are_inside_the_margin_on_every_frame(plans: dict[str, Any]) -> None:
    plan = plans["all"]
    motion = plan.replay.robots[0]
    corners = robot_points(motion, link_bounds(motion.robot, plan.chains[0]), np.arange(plan.replay.num_frames))
    assert inside_margin(plan.picture, corners) <= 1 + 1e-6
    assert corners[:, 2].min() <= 0.0 + 1e-9  # the base box reaches the floor: its bottom corners were framed


def huge_cloud(frame_end: int) -> DisplayTrack:
    """An 80 m x 60 m floor of points shown on every frame."""
    rng = np.random.default_rng(5)
    points = np.concatenate([rng.uniform([-40, -30, 0], [40, 30, 0.1], (2000, 3)),
                             [[-40, -30, 0], [40, 30, 0.1]]]).astype(np.float32)
    geometry = PointSet(points, np.ones((len(points), 4), np.float32), np.array([len(points)]),
                        np.array([1], np.int32), np.array([frame_end + 1], np.int32), np.zeros(1, np.int64), 0.005)
    return DisplayTrack("/floor", "sensor_msgs/msg/PointCloud2", "points", geometry, DisplayCounts(1, 1))


def speck_camera(plan: Any, camera: str, *, still: bool = True, video: bool = False) -> Any:
    return plan_scene_camera(plan.replay, plan.chains, plan.resources, [huge_cloud(plan.replay.frame_end)],
                             DisplayOptions(), lambda topics, options: [], camera=camera, still=still, video=video)


def robot_share(plan: Any, picture: PictureCamera) -> float:
    motion = plan.replay.robots[0]
    corners = robot_points(motion, link_bounds(motion.robot, plan.chains[0]), np.array([plan.replay.num_frames - 1]))
    return float(np.max(np.ptp(picture.pixels(corners), axis=0))) / picture.resolution[1]


def test_a_still_never_shows_its_robot_as_a_speck(plans: dict[str, Any]) -> None:
    plan = plans["auto"]
    everything = speck_camera(plan, "all")
    assert everything.notes == []
    assert robot_share(plan, everything.picture) < 0.05  # a 0.6 m robot on an 80 m floor
    close = speck_camera(plan, "auto")
    assert robot_share(plan, close.picture) >= ROBOT_MIN_SHARE
    (note,) = close.notes
    assert "--camera all" in note and "neighbourhood" in note
    # the floor is still there, cut to the neighbourhood, which holds the robot whole
    assert inside_margin(close.picture, close.framing.robot_points) <= 1 + 1e-6
    diagonal = np.linalg.norm(np.ptp(close.framing.robot_points, axis=0))
    assert close.picture.placement.distance < 3 * NEIGHBOURHOOD_DIAGONALS * diagonal
    same = speck_camera(plan, "frame")
    assert same.notes and robot_share(plan, same.picture) >= ROBOT_MIN_SHARE
    # the lights and the ground stand under the robot where the still shows it, a video's under its first frame
    np.testing.assert_allclose(close.framing.start_points.min(axis=0), close.framing.robot_points.min(axis=0))
    np.testing.assert_allclose(close.framing.start_points.max(axis=0), close.framing.robot_points.max(axis=0))
    video = speck_camera(plan, "auto", still=False, video=True)
    np.testing.assert_array_equal(video.framing.start_points,
                                  plan_framing(plan.replay, plan.chains, plan.resources).start_points)
    assert not np.allclose(video.framing.start_points.mean(axis=0), close.framing.start_points.mean(axis=0))
    saved = speck_camera(plan, "frame", still=False)  # the last frame framed for a .blend rendered later
    assert saved.notes and robot_share(plan, saved.picture) >= ROBOT_MIN_SHARE


def test_a_video_and_a_robot_that_fills_the_picture_keep_the_whole_view(plans: dict[str, Any]) -> None:
    plan = plans["auto"]
    assert speck_camera(plan, "auto", still=False, video=True).notes == []
    # the session's own displays do not dwarf the robot: no neighbourhood
    assert plans["auto"].notes == [] and robot_share(plan, plans["auto"].picture) >= ROBOT_MIN_SHARE


def test_a_robotless_still_frames_its_own_frame_when_the_replay_dwarfs_it(plans: dict[str, Any]) -> None:
    """A scan near the origin for most of the replay, then one 50 m away on the last frame: the still of the last
    frame shows that scan, not a corner of the whole run."""
    replay = dataclasses.replace(plans["auto"].replay, robots=[])
    last = replay.frame_end
    rng = np.random.default_rng(9)
    points = np.concatenate([rng.uniform([0, 0, 0], [1, 1, 0.2], (200, 3)),
                             rng.uniform([50, 0, 0], [51, 1, 0.2], (200, 3))]).astype(np.float32)
    geometry = PointSet(points, np.ones((400, 4), np.float32), np.array([200, 200]), np.array([1, last], np.int32),
                        np.array([last, last + 1], np.int32), np.zeros(2, np.int64), 0.005)
    tracks = [DisplayTrack("/scan", "sensor_msgs/msg/LaserScan", "points", geometry, DisplayCounts(2, 2))]

    def camera(mode: str, still: bool = True) -> Any:
        return plan_scene_camera(replay, [], {}, tracks, DisplayOptions(), lambda topics, options: [], camera=mode,
                                 still=still)

    close = camera("auto")
    assert close.framing.frame_numbers.tolist() == [last]
    (note,) = close.notes
    assert "--camera all" in note
    assert picture_share(close.picture, points[200:].astype(np.float64)) > 0.5
    for everything in (camera("all"), camera("auto", still=False)):
        assert everything.notes == [] and len(everything.framing.frame_numbers) > 1
        assert picture_share(everything.picture, points[200:].astype(np.float64)) < 0.1
