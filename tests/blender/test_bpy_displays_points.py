"""Point displays on real bpy: the evaluated world-space point cloud at each frame equals the points a reference
model says are shown there (TF at each header stamp, replacement, decay), with their colours and radius."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, T_world, frames, moving_lookup, sorted_rows, transform_points  # noqa: E402

from apollo_blender_core.blender.displays import add_points, apply_displays  # noqa: E402
from apollo_blender_core.blender.displays.points import apply_points, message_blocks  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, PointCloud  # noqa: E402

RNG = np.random.default_rng(8)
FPS = 10


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def evaluated_points(obj: Any, frame: int, attribute: str = "position") -> np.ndarray:
    """The evaluated point cloud's ``attribute`` at ``frame`` (positions in world space)."""
    bpy.context.scene.frame_set(frame)
    geometry = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).evaluated_geometry()
    cloud = geometry.pointcloud
    if cloud is None or len(cloud.points) == 0:
        return np.zeros((0, 3 if attribute == "position" else 4))
    data = cloud.attributes[attribute].data
    width = {"position": 3, "radius": 1}.get(attribute, 4)
    values = np.empty(len(data) * width, np.float32)
    data.foreach_get({"position": "vector", "radius": "value"}.get(attribute, "color"), values)
    values = values.reshape(-1, width).astype(np.float64)
    if attribute != "position":
        return values
    M = np.array(obj.matrix_world)
    return values @ M[:3, :3].T + M[:3, 3]


def clouds_topic(log_times_s: list[float], n: int = 40) -> tuple[DisplayMessages, list[PointCloud]]:
    clouds = [PointCloud("sensor", round(t * S) - S // 2, RNG.uniform(-2, 2, (n, 3)), None, None,
                         RNG.uniform(0, 10, n).astype(np.float32), 1, n, ()) for t in log_times_s]
    times = np.array([round(t * S) for t in log_times_s], np.int64)
    return DisplayMessages("/lidar/points", POINT_CLOUD2_TYPE, times, clouds), clouds


def apply(topic: DisplayMessages, **options: Any) -> Any:
    stamps, numbers = frames(FPS, 4.0)
    tracks = plan_displays([topic], stamps, numbers, "world", moving_lookup, 0, DisplayOptions(**options))
    collections = apply_displays(tracks)
    (obj,) = collections[topic.topic].objects
    return obj, tracks[0]


def reference_shown(clouds: list[PointCloud], log_times_s: list[float], frame: int, decay_s: float) -> np.ndarray:
    """World points shown on Blender ``frame`` (frame 1 = log time 0), from the message model alone."""
    now = (frame - 1) / FPS
    arrived = [k for k, t in enumerate(log_times_s) if t <= now + 1e-9]
    if decay_s == 0:
        shown = arrived[-1:]
    else:
        shown = [k for k in arrived if now < log_times_s[k] + decay_s - 1e-9]
    parts = [transform_points(T_world("sensor", clouds[k].stamp_ns), clouds[k].points) for k in shown]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


@pytest.mark.parametrize("decay_s", [0.0, 0.35])
def test_evaluated_clouds_match_the_reference_at_the_frames_around_each_message(decay_s: float) -> None:
    log_times = [0.25, 0.8, 0.95, 1.6, 3.0]
    topic, clouds = clouds_topic(log_times)
    obj, _ = apply(topic, decay_s=decay_s, point_size_m=0.04)
    assert obj.users_collection[0].name == "displays/lidar/points"
    around = sorted({f for t in log_times for f in (int(t * FPS) + 1, int(t * FPS) + 2, int(t * FPS) + 3)} | {1, 41})
    shown_sizes = set()
    for frame in around:
        expected = reference_shown(clouds, log_times, frame, decay_s)
        got = evaluated_points(obj, frame)
        assert got.shape == expected.shape, frame
        np.testing.assert_allclose(sorted_rows(got), sorted_rows(expected), atol=1e-5, err_msg=f"frame {frame}")
        shown_sizes.add(got.shape[0])
    assert 0 in shown_sizes and (80 in shown_sizes) == (decay_s > 0)  # decaying clouds overlap; replaced ones not
    np.testing.assert_allclose(evaluated_points(obj, 12, "radius"), 0.02, atol=1e-7)


def test_evaluated_colours_follow_their_points() -> None:
    topic, _ = clouds_topic([0.0], n=25)
    obj, track = apply(topic)
    positions, colors = evaluated_points(obj, 3), evaluated_points(obj, 3, "apollo_color")
    g = track.geometry
    order_got, order_planned = np.lexsort(positions.T[::-1]), np.lexsort(g.points.astype(np.float64).T[::-1])
    np.testing.assert_allclose(colors[order_got], g.colors[order_planned], atol=1e-6)
    assert np.ptp(colors[:, 0]) > 0.1  # intensity colouring: not one colour


def test_add_points_paper_builder_with_spans_and_colours() -> None:
    points = RNG.uniform(-1, 1, (6, 3))
    obj = add_points(points, colors=(1.0, 0.0, 0.0), radius=0.05, start_frames=[1, 1, 1, 5, 5, 5],
                     end_frames=[5, 5, 5, 9, 9, 9], name="cloud")
    np.testing.assert_allclose(sorted_rows(evaluated_points(obj, 2)), sorted_rows(points[:3]), atol=1e-6)
    np.testing.assert_allclose(sorted_rows(evaluated_points(obj, 5)), sorted_rows(points[3:]), atol=1e-6)
    assert evaluated_points(obj, 9).shape == (0, 3)
    np.testing.assert_allclose(evaluated_points(obj, 6, "apollo_color"), [[1, 0, 0, 1]] * 3, atol=1e-7)
    always = add_points(points[:2], name="always")
    assert evaluated_points(always, -100).shape == (2, 3) and evaluated_points(always, 10**6).shape == (2, 3)


def scene_collection(name: str) -> Any:
    collection = bpy.data.collections.new(name)
    bpy.context.scene.collection.children.link(collection)
    return collection


def visible_points(objects: list[Any], frame: int) -> np.ndarray:
    """The evaluated world points at ``frame`` of the ``objects`` not hidden there (the union a render shows)."""
    bpy.context.scene.frame_set(frame)
    parts = [evaluated_points(obj, frame) for obj in objects if not (obj.hide_viewport or obj.hide_render)]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


@pytest.mark.parametrize("decay_s", [0.0, 0.35])
def test_blocks_show_the_same_points_as_one_object_and_hide_outside_their_span(decay_s: float) -> None:
    log_times = [0.25, 0.5, 0.8, 0.95, 1.6, 2.2, 3.0]
    topic, _ = clouds_topic(log_times, n=30)
    stamps, numbers = frames(FPS, 4.0)
    (track,) = plan_displays([topic], stamps, numbers, "world", moving_lookup, 0, DisplayOptions(decay_s=decay_s))
    whole, blocks = (apply_points(track, scene_collection(name), **kw)
                     for name, kw in (("one", {}), ("blocks", {"points_per_block": 70})))
    assert len(whole) == 1 and len(blocks) == 3  # 7 messages of 30 points, about 70 per block
    assert [obj.name for obj in blocks] == [f"displays/lidar/points/points/{k}" for k in range(3)]
    assert sum(len(obj.data.vertices) for obj in blocks) == len(whole[0].data.vertices) == 210
    g = track.geometry
    bounds = message_blocks(g.counts, 70)
    hidden_somewhere = False
    for frame in range(-2, 44):
        expected = sorted_rows(visible_points(whole, frame))
        np.testing.assert_array_equal(sorted_rows(visible_points(blocks, frame)), expected, err_msg=f"frame {frame}")
        for obj, first, stop in zip(blocks, bounds[:-1], bounds[1:], strict=True):
            shown = bool(g.start_frame[first:stop].min() <= frame < g.end_frame[first:stop].max())
            assert obj.hide_viewport == obj.hide_render == (not shown), (obj.name, frame)
            hidden_somewhere |= not shown
    assert hidden_somewhere
