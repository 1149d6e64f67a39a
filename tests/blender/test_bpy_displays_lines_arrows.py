"""Paths, polygons, poses and odometry on real bpy: the evaluated tubes are centred on the expected world points
and the evaluated arrows have their tips at position + length * x axis, on exactly the frames the message model
says (replacement, odometry's keep count)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, T_world, frames, moving_lookup, sorted_rows, transform_points  # noqa: E402

from apollo_blender_core.blender.displays import add_arrows, add_polyline, apply_displays  # noqa: E402
from apollo_blender_core.blender.displays.arrows import ARROW_SECTIONS  # noqa: E402
from apollo_blender_core.blender.geometry_nodes import TUBE_SECTIONS  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.poses import (  # noqa: E402
    ODOMETRY_TYPE,
    PATH_TYPE,
    POLYGON_STAMPED_TYPE,
    POSE_STAMPED_TYPE,
    Odometry,
    Path,
    Polygon,
    PoseStamped,
)

RNG = np.random.default_rng(21)
FPS = 10
ARROW_VERTICES = 2 * ARROW_SECTIONS + ARROW_SECTIONS + 1  # shaft: two rings; head: a ring and the tip


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def evaluated_vertices(obj: Any, frame: int) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data  # the evaluated mesh
    if len(mesh.vertices) == 0:
        return np.zeros((0, 3))
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    M = np.array(obj.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def ring_centres(vertices: np.ndarray) -> np.ndarray:
    """The centre of each tube ring (Curve to Mesh puts TUBE_SECTIONS vertices around every curve point)."""
    return vertices.reshape(-1, TUBE_SECTIONS, 3).mean(axis=1)


def apply(msgtype: str, messages: list[Any], log_times_s: list[float], **options: Any) -> Any:
    stamps, numbers = frames(FPS, 4.0)
    topic = DisplayMessages("/viz/t", msgtype, np.array([round(t * S) for t in log_times_s], np.int64), messages)
    tracks = plan_displays([topic], stamps, numbers, "world", moving_lookup, 0, DisplayOptions(**options))
    (obj,) = apply_displays(tracks)["/viz/t"].objects
    return obj


def latest(log_times_s: list[float], frame: int) -> int | None:
    """The message shown on ``frame`` when each replaces the last (frame 1 = log time 0)."""
    arrived = [k for k, t in enumerate(log_times_s) if t <= (frame - 1) / FPS + 1e-9]
    return arrived[-1] if arrived else None


def test_paths_evaluate_to_tubes_along_the_posed_points_one_path_at_a_time() -> None:
    log_times = [0.5, 1.5, 2.2]
    paths = [Path("base", round(t * S) - 2 * S // 5, RNG.uniform(-2, 2, (4 + k, 3)),
                  np.tile([0, 0, 0, 1.0], (4 + k, 1)), np.zeros(4 + k, np.int64)) for k, t in enumerate(log_times)]
    obj = apply(PATH_TYPE, paths, log_times, line_width_m=0.04)
    for frame in (1, 5, 6, 7, 15, 16, 17, 22, 23, 24, 41):
        k = latest(log_times, frame)
        got = evaluated_vertices(obj, frame)
        if k is None:
            assert got.shape == (0, 3), frame
            continue
        expected = transform_points(T_world("base", paths[k].stamp_ns), paths[k].positions)
        centres = ring_centres(got)
        np.testing.assert_allclose(sorted_rows(centres), sorted_rows(expected), atol=1e-5, err_msg=f"frame {frame}")
        radii = np.linalg.norm(got.reshape(-1, TUBE_SECTIONS, 3) - centres[:, None], axis=2)
        np.testing.assert_allclose(radii, 0.02, atol=1e-5)


def test_polygons_close_and_add_polyline_draws_one_open_line() -> None:
    corners = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0.5]], dtype=np.float64)
    obj = apply(POLYGON_STAMPED_TYPE, [Polygon("world", 0, corners)], [0.0])
    np.testing.assert_allclose(sorted_rows(ring_centres(evaluated_vertices(obj, 1))), sorted_rows(corners),
                               atol=1e-5)
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    assert len(mesh.polygons) == 4 * TUBE_SECTIONS  # a closed tube: one band of faces per corner, no caps
    line = add_polyline(corners, radius=0.1, color=(0, 0, 1))
    mesh = line.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    assert len(mesh.polygons) == 3 * TUBE_SECTIONS  # open: three segments
    np.testing.assert_allclose(sorted_rows(ring_centres(evaluated_vertices(line, 1))), sorted_rows(corners),
                               atol=1e-5)


def arrow_tips(poses: np.ndarray, length: float) -> np.ndarray:
    return np.array([T[:3, 3] + length * T[:3, 0] for T in poses]).reshape(-1, 3)


def assert_arrows(got: np.ndarray, poses: np.ndarray, length: float, head_radius: float) -> None:
    """``got`` holds exactly one arrow per pose: the tip at pose + length * x and every vertex within the arrow's
    bounding cylinder."""
    assert got.shape == (len(poses) * ARROW_VERTICES, 3)
    for tip in arrow_tips(poses, length):
        assert np.linalg.norm(got - tip, axis=1).min() < 1e-5
    arrows = got.reshape(len(poses), ARROW_VERTICES, 3)  # realised instance after instance, in point order
    for T, vertices in zip(poses, arrows, strict=True):
        local = (vertices - T[:3, 3]) @ T[:3, :3]
        assert local[:, 0].min() > -1e-5 and local[:, 0].max() < length + 1e-5
        assert np.linalg.norm(local[:, 1:], axis=1).max() < head_radius + 1e-5


def test_pose_arrows_have_their_tips_at_position_plus_length_along_x() -> None:
    log_times = [0.5, 1.7]
    poses = []
    for t in log_times:
        q = RNG.normal(size=4)
        poses.append(PoseStamped("sensor", round(t * S) - 2 * S // 5, RNG.uniform(-1, 1, 3), q / np.linalg.norm(q)))
    obj = apply(POSE_STAMPED_TYPE, poses, log_times)
    for frame in (5, 6, 7, 17, 18, 30):
        k = latest(log_times, frame)
        got = evaluated_vertices(obj, frame)
        if k is None:
            assert got.shape == (0, 3)
            continue
        x, y, z, w = poses[k].orientation
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        T_pose = np.eye(4)
        T_pose[:3, :3], T_pose[:3, 3] = R, poses[k].position
        assert_arrows(got, (T_world("sensor", poses[k].stamp_ns) @ T_pose)[None], 1.3, 0.1)


def test_odometry_shows_the_last_keep_arrows() -> None:
    log_times = [0.1 * k for k in range(12)]
    zeros = np.zeros((6, 6))
    messages = [Odometry("world", round(t * S), "base", np.array([0.2 * k, 0.1 * k, 0.0]),
                         np.array([0.0, 0.0, math.sin(0.1 * k), math.cos(0.1 * k)]), zeros, np.zeros(3), np.zeros(3),
                         zeros) for k, t in enumerate(log_times)]
    obj = apply(ODOMETRY_TYPE, messages, log_times, odometry_keep=4, arrow_scale=0.5, odometry_spacing=0.0)
    for frame in (1, 2, 4, 6, 9, 12, 20):
        newest = latest(log_times, frame)
        assert newest is not None
        shown = range(max(0, newest - 3), newest + 1)
        poses = []
        for k in shown:
            c, s = math.cos(0.2 * k), math.sin(0.2 * k)
            poses.append(np.array([[c, -s, 0, 0.2 * k], [s, c, 0, 0.1 * k], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
        assert_arrows(evaluated_vertices(obj, frame), np.array(poses), 0.65, 0.05)


def test_add_arrows_paper_builder() -> None:
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, 3] = [[0, 0, 0], [1, 0, 0], [0, 2, 0]]
    T[2, :3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # turned 90 degrees about z: points along +y
    obj = add_arrows(T, shaft_length=0.5, head_length=0.2, head_radius=0.08, colors=(0, 1, 0))
    got = evaluated_vertices(obj, 1)
    assert_arrows(got, T, 0.7, 0.08)
    np.testing.assert_allclose(arrow_tips(T, 0.7)[2], [0, 2.7, 0], atol=1e-12)


def test_flat_colours_are_contrasted_against_the_background_the_scene_shows() -> None:
    from apollo_blender_core.blender.scene import PAPER_BACKGROUND_RGB
    from apollo_blender_core.model.colors import linear_to_srgb

    np.testing.assert_allclose(linear_to_srgb(PAPER_BACKGROUND_RGB), DisplayOptions().background_srgb, atol=1e-6)
