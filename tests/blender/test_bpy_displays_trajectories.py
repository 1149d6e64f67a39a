"""Planned trajectories on real bpy: every ghost's evaluated link frames equal the base pose times FK of its planned
state (1e-5), ghosts carry the gradient and show only while their plan is the latest, and the translucent copy
plays each plan from its arrival and holds its last state until the next."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, T_world, frames, moving_lookup  # noqa: E402
from support.robots import ARM_URDF  # noqa: E402

from apollo_blender_core.blender.displays import apply_displays  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.trajectory import JOINT_TRAJECTORY_TYPE, JointTrajectoryMsg  # noqa: E402
from apollo_blender_core.urdd.robots import load_robot  # noqa: E402

RNG = np.random.default_rng(12)


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def trajectory_scene(log_s: list[float], animate: bool) -> tuple[Any, Any, dict[str, Any]]:
    robot = load_robot(ARM_URDF)
    plans = [JointTrajectoryMsg("", round((t - 0.1) * S), ("elbow", "shoulder", "wrist"),
                                np.round(np.linspace(0, 0.6, 7) * S).astype(np.int64), RNG.uniform(-2, 2, (7, 3)),
                                None) for t in log_s]
    messages = DisplayMessages("/planned", JOINT_TRAJECTORY_TYPE, np.array([round(t * S) for t in log_s]), plans)
    stamps, numbers = frames(10, 3.0)
    (track,) = plan_displays([messages], stamps, numbers, "world", moving_lookup, 0,
                             DisplayOptions(trajectory_ghosts=4, animate_trajectory=animate), robot)
    roots = apply_displays([track])["/planned"]
    return robot, track, {c.name: c for c in roots.children}


def link_frames(collection: Any, robot: Any, frame: int) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return np.array([np.array(collection.objects[f"{collection.name}:{link}"].evaluated_get(depsgraph).matrix_world)
                     for link in robot.link_names])


def shown(collection: Any, frame: int) -> bool:
    bpy.context.scene.frame_set(frame)
    meshes = [o for o in collection.objects if o.type == "MESH"]
    states = {not o.hide_render and not o.hide_viewport for o in meshes}
    assert len(meshes) == 4 and len(states) == 1
    return states.pop()


def test_ghosts_are_fk_of_the_planned_states_and_replace_each_other() -> None:
    robot, track, collections = trajectory_scene([0.5, 1.5], animate=False)
    assert len(collections) == 8  # two plans of four ghosts
    for k, motion in enumerate(track.geometry.motions):
        stamp = round(([0.5, 1.5][k] - 0.1) * S)
        for g, point in enumerate(motion.ghost_points):
            collection = collections[f"displays/planned:{k}:{g}"]
            expected = T_world("base", stamp) @ robot.fk(motion.states[point])
            np.testing.assert_allclose(link_frames(collection, robot, motion.start_frame), expected, atol=1e-5)
            mesh = next(o for o in collection.objects if o.type == "MESH")
            np.testing.assert_allclose(mesh.color[:3], motion.ghost_colors[g][:3], atol=1e-6)
    first, second = collections["displays/planned:0:0"], collections["displays/planned:1:3"]
    for frame, expect_first, expect_second in ((5, False, False), (6, True, False), (15, True, False),
                                               (16, False, True), (31, False, True)):
        assert (shown(first, frame), shown(second, frame)) == (expect_first, expect_second), frame


def test_the_translucent_copy_plays_each_plan_and_holds_its_last_state() -> None:
    robot, track, collections = trajectory_scene([0.5, 1.5], animate=True)
    animated = collections["displays/planned:animation"]
    first, second = track.geometry.motions
    for frame, motion, point in ((6, first, 0), (9, first, 3), (12, first, 6), (15, first, 6), (16, second, 0),
                                 (19, second, 3), (25, second, 6)):
        stamp = round(([0.5, 1.5][motion is second] - 0.1) * S)
        expected = T_world("base", stamp) @ robot.fk(motion.states[point])
        np.testing.assert_allclose(link_frames(animated, robot, frame), expected, atol=1e-5, err_msg=str(frame))
    assert not shown(animated, 5) and shown(animated, 6) and shown(animated, 30)
    mesh = next(o for o in animated.objects if o.type == "MESH")
    assert mesh.color[3] == pytest.approx(track.geometry.animation_alpha)
