"""Display updaters on real bpy: a newer track of a topic (paths of other sizes, odometry of another arrow shape,
maps of another size) shown on the objects its applier made evaluates, on every frame, to what a fresh applier
call on it gives, with the same objects, meshes and images; planes on other frame spans are refused."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, frames, moving_lookup  # noqa: E402
from support.textures import assert_same_textures  # noqa: E402

from apollo_blender_core.blender.displays import DISPLAY_UPDATERS, apply_displays  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.occupancy import OCCUPANCY_GRID_TYPE, OccupancyGrid  # noqa: E402
from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE, PATH_TYPE, Odometry, Path  # noqa: E402

RNG = np.random.default_rng(8)
FRAMES = (1, 6, 9, 16, 22, 30, 41)


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def plan(msgtype: str, messages: list[Any], log_times_s: list[float], **options: Any) -> Any:
    stamps, numbers = frames(10, 4.0)
    topic = DisplayMessages("/t", msgtype, np.array([round(t * S) for t in log_times_s], np.int64), messages)
    (track,) = plan_displays([topic], stamps, numbers, "world", moving_lookup, 0, DisplayOptions(**options))
    return track


def evaluated(obj: Any, frame: int) -> np.ndarray:
    """(n, 3) world vertices of the evaluated object on ``frame`` (none while it is hidden)."""
    bpy.context.scene.frame_set(frame)
    if obj.hide_viewport:
        return np.zeros((0, 3))
    evaluated_obj = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated_obj.data
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    M = np.array(evaluated_obj.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def updated_and_fresh(first: Any, newer: Any) -> tuple[list[Any], list[Any]]:
    """The objects of ``first`` after showing ``newer`` on them (checked to be the same objects and data), and the
    objects of ``newer`` applied afresh."""
    objects = list(apply_displays([first])["/t"].objects)
    data = [obj.data for obj in objects]
    meshes = len(bpy.data.meshes)
    assert DISPLAY_UPDATERS[first.kind](first, newer, objects)
    assert [obj.data for obj in objects] == data and len(bpy.data.meshes) == meshes
    parent = bpy.data.collections.new("fresh")
    bpy.context.scene.collection.children.link(parent)
    fresh = apply_displays([newer], parent)["/t"].objects
    return sorted(objects, key=lambda o: o.name), sorted(fresh, key=lambda o: o.name)


def assert_same_on_every_frame(objects: list[Any], fresh: list[Any]) -> None:
    sizes = set()
    for frame in FRAMES:
        for obj, built in zip(objects, fresh, strict=True):
            got = evaluated(obj, frame)
            np.testing.assert_allclose(got, evaluated(built, frame), atol=1e-6, err_msg=f"{obj.name} on frame {frame}")
            sizes.add(len(got))
    assert len(sizes) >= 2  # the frames see the track's elements come and go


def paths(sizes: list[int], log_times: list[float]) -> list[Path]:
    return [Path("base", round(t * S) - S // 5, RNG.uniform(-2, 2, (n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)),
                 np.zeros(n, np.int64)) for n, t in zip(sizes, log_times, strict=True)]


def test_paths_of_other_sizes_and_times_update_in_place() -> None:
    first = plan(PATH_TYPE, paths([4, 6], [0.5, 1.5]), [0.5, 1.5], line_width_m=0.04)
    newer = plan(PATH_TYPE, paths([3, 9, 2], [0.2, 0.9, 2.2]), [0.2, 0.9, 2.2], line_width_m=0.08)
    objects, fresh = updated_and_fresh(first, newer)
    assert len(objects[0].data.vertices) == 14 and len(objects[0].data.edges) == 11
    assert_same_on_every_frame(objects, fresh)


def test_odometry_with_another_arrow_shape_updates_in_place() -> None:
    def odometry(count: int, step: float) -> tuple[list[Odometry], list[float]]:
        zeros = np.zeros((6, 6))
        times = [0.1 * k for k in range(count)]
        return [Odometry("world", round(t * S), "base", np.array([step * k, 0.1 * k, 0.0]),
                         np.array([0.0, 0.0, math.sin(0.1 * k), math.cos(0.1 * k)]), zeros, np.zeros(3),
                         np.zeros(3), zeros) for k, t in enumerate(times)], times

    first = plan(ODOMETRY_TYPE, *odometry(6, 0.2), odometry_keep=3)
    newer = plan(ODOMETRY_TYPE, *odometry(12, 0.3), odometry_keep=5, arrow_scale=0.5)
    objects, fresh = updated_and_fresh(first, newer)
    assert objects[0].modifiers[0].node_group == fresh[0].modifiers[0].node_group
    assert_same_on_every_frame(objects, fresh)


def maps(shape: tuple[int, int], log_times: list[float]) -> Any:
    T_origin = np.eye(4)
    T_origin[:3, 3] = (-1.0, 0.5, 0.02)
    grids = [OccupancyGrid("base", round((t - 0.1) * S), 0.1, shape[1], shape[0], T_origin,
                           RNG.integers(-1, 101, shape).astype(np.int8), 0) for t in log_times]
    return plan(OCCUPANCY_GRID_TYPE, grids, log_times)


def test_maps_of_another_size_on_the_same_spans_update_in_place_and_others_are_refused() -> None:
    first, newer = maps((5, 8), [0.25, 1.0]), maps((7, 3), [0.25, 1.0])
    objects, fresh = updated_and_fresh(first, newer)
    assert_same_on_every_frame(objects, fresh)
    assert_same_textures(objects, fresh, (3, 7))
    update = DISPLAY_UPDATERS[first.kind]
    assert not update(newer, maps((7, 3), [0.25, 1.6]), objects)  # another span: the keys would be wrong
    assert not update(newer, maps((7, 3), [0.25, 1.0, 2.0]), objects)  # another number of versions
