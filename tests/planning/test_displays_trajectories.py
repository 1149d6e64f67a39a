"""Planned trajectories (JointTrajectory, DisplayTrajectory): states mapped by joint name onto the robot, ghost
waypoints and their gradient, base poses from TF or from a multi-DOF (virtual) joint, a robot's own floating joint
set from its transforms, replacement of plans and the animation's frames."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_messages import cdr, display_trajectory, reference_matrices
from support.display_scenes import S, T_world, frames, moving_lookup
from support.robots import ARM_URDF, JOINT_ZOO_URDF

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays
from apollo_blender_core.planning.displays.trajectories import EARLY_COLOR, LATE_COLOR, ghost_points
from apollo_blender_core.session.decode.display_decoders import decode_display
from apollo_blender_core.session.decode.trajectory import (
    DISPLAY_TRAJECTORY_TYPE,
    JOINT_TRAJECTORY_TYPE,
    DisplayTrajectory,
    JointTrajectoryMsg,
    MultiDOFTrajectory,
    RobotStateMsg,
    RobotTrajectory,
)
from apollo_blender_core.urdd.robots import load_robot

ODOM_IN_WORLD = reference_matrices(np.array([0.5, -1.0, 0.0, 0.0, 0.0, 0.2588190, 0.9659258]))
RNG = np.random.default_rng(8)


def lookup(target: str, source: str, stamps_ns: Any) -> np.ndarray | None:
    """``moving_lookup`` plus a static ``odom`` frame."""
    if target == "world" and source == "odom":
        return np.repeat(ODOM_IN_WORLD[None], np.asarray(stamps_ns).size, axis=0)
    return moving_lookup(target, source, stamps_ns)


def plan(messages: list[Any], log_s: list[float], robot: Any, msgtype: str = JOINT_TRAJECTORY_TYPE,
         **options: Any) -> Any:
    stamps, numbers = frames(10, 6.0)
    topic = DisplayMessages("/plan", msgtype, np.array([round(t * S) for t in log_s], np.int64), messages)
    (track,) = plan_displays([topic], stamps, numbers, "world", lookup, 0, DisplayOptions(**options), robot)
    return track


def joint_trajectory(names: list[str], positions: Any, times_s: Any, stamp_ns: int = 0) -> JointTrajectoryMsg:
    return JointTrajectoryMsg("", stamp_ns, tuple(names), np.round(np.asarray(times_s) * S).astype(np.int64),
                              np.asarray(positions, dtype=np.float64), None)


def multi_dof(names: list[str], poses: np.ndarray, times_s: Any, frame: str = "odom") -> MultiDOFTrajectory:
    """``poses`` (T, m, 7)."""
    return MultiDOFTrajectory(frame, 0, tuple(names), np.round(np.asarray(times_s) * S).astype(np.int64),
                              poses[..., :3].copy(), poses[..., 3:].copy())


def test_joint_trajectory_states_ghosts_and_the_root_posed_by_tf() -> None:
    arm = load_robot(ARM_URDF)
    positions = RNG.uniform(-2, 2, (20, 3))
    stamp = round(1.1 * S)
    message = joint_trajectory(["wrist", "shoulder", "elbow"], positions, np.linspace(0, 1.9, 20), stamp)
    track = plan([message], [1.2], arm, trajectory_ghosts=5)
    (motion,) = track.geometry.motions
    np.testing.assert_allclose(motion.states, positions[:, [1, 2, 0]])
    assert motion.ghost_points.tolist() == [0, 5, 10, 14, 19]
    np.testing.assert_allclose(motion.ghost_colors[0], EARLY_COLOR)
    np.testing.assert_allclose(motion.ghost_colors[-1], LATE_COLOR)
    np.testing.assert_allclose(motion.T_world_base, np.repeat(T_world("base", stamp)[None], 20, axis=0))
    # the animation starts on the arrival frame (t = 1.2 s -> frame 13) and plays at 10 frames per second
    np.testing.assert_allclose(motion.animation_frames, 13 + np.linspace(0, 19, 20), atol=1e-6)
    assert (motion.start_frame, motion.end_frame) == (13, 2**31 - 1)


def test_ghost_points_take_first_and_last_and_all_when_few() -> None:
    assert ghost_points(3, 8).tolist() == [0, 1, 2]
    assert ghost_points(100, 2).tolist() == [0, 99]


def test_display_trajectory_start_state_segments_and_virtual_joint_base() -> None:
    arm = load_robot(ARM_URDF)
    decoded = decode_display(DISPLAY_TRAJECTORY_TYPE, cdr(display_trajectory(RNG), DISPLAY_TRAJECTORY_TYPE))
    assert isinstance(decoded, DisplayTrajectory)
    track = plan([decoded], [0.5], arm, msgtype=DISPLAY_TRAJECTORY_TYPE)
    (motion,) = track.geometry.motions
    first, second = decoded.trajectories
    expected_states = np.concatenate([first.joint.positions, second.joint.positions])
    np.testing.assert_allclose(motion.states, expected_states)
    end_of_first = first.joint.times_from_start_ns[-1]
    assert motion.times_from_start_ns.tolist() == [*first.joint.times_from_start_ns.tolist(),
                                                   *(end_of_first + second.joint.times_from_start_ns).tolist()]
    # the start state's virtual joint holds for the first trajectory, the second moves the base (frame odom)
    start = decoded.trajectory_start.T_parent_joint[0]
    np.testing.assert_allclose(motion.T_world_base[:4], np.repeat((ODOM_IN_WORLD @ start)[None], 4, axis=0),
                               atol=1e-12)
    np.testing.assert_allclose(motion.T_world_base[4:], ODOM_IN_WORLD @ second.multi_dof.T_parent_joint[:, 0],
                               atol=1e-12)
    assert np.all(np.diff(motion.animation_frames) > 0)


def test_a_robot_floating_joint_is_set_from_multi_dof_transforms() -> None:
    zoo = load_robot(JOINT_ZOO_URDF)
    poses = np.concatenate([RNG.uniform(-1, 1, (4, 1, 3)), RNG.normal(size=(4, 1, 4))], axis=2)
    poses[..., 3:] /= np.linalg.norm(poses[..., 3:], axis=-1, keepdims=True)
    empty = JointTrajectoryMsg("", 0, (), np.zeros(0, np.int64), None, None)
    trajectory = RobotTrajectory(empty, multi_dof(["float"], poses, [0, 1, 2, 3], frame=""))
    start = RobotStateMsg(("spin", "lift"), np.array([0.4, 0.2]), (), np.zeros((0, 3)), np.zeros((0, 4)))
    track = plan([DisplayTrajectory("zoo", (trajectory,), start)], [0.3], zoo, msgtype=DISPLAY_TRAJECTORY_TYPE)
    (motion,) = track.geometry.motions
    body = zoo.link_index("body")
    T_root_body = zoo.fk(motion.states)[:, body]
    float_origin = zoo.joint("float").origin
    np.testing.assert_allclose(T_root_body, float_origin @ reference_matrices(poses[:, 0]), atol=1e-9)
    assert motion.states[:, zoo.dof_index("spin")].tolist() == [0.4] * 4
    # no base joint among the multi-DOF joints: the root is posed by TF (the zoo's root "world" is the fixed frame)
    np.testing.assert_allclose(motion.T_world_base, np.repeat(np.eye(4)[None], 4, axis=0))


def test_plans_replace_each_other_bounded_and_unknown_names_reported() -> None:
    arm = load_robot(ARM_URDF)
    plans = [joint_trajectory(["shoulder", "ghost_joint"], [[k, 0.0], [k + 0.5, 0.0]], [0, 1]) for k in range(6)]
    track = plan(plans, [0.5 + 0.5 * k for k in range(6)], arm)
    spans = [(m.start_frame, m.end_frame) for m in track.geometry.motions]
    assert spans[:5] == [(6, 11), (11, 16), (16, 21), (21, 26), (26, 31)] and spans[5][0] == 31
    assert sum("ghost_joint" in p for p in track.problems) == 1
    bounded = plan(plans, [0.5 + 0.5 * k for k in range(6)], arm, max_versions=2)
    assert [m.states[0, 0] for m in bounded.geometry.motions] == [0.0, 5.0]
    assert (bounded.geometry.motions[0].start_frame, bounded.geometry.motions[0].end_frame) == (6, 31)


def test_without_robot_tf_or_options() -> None:
    message = joint_trajectory(["shoulder"], [[0.1]], [0])
    track = plan([message], [0.5], None)
    assert track.geometry is None and any("robot model" in p for p in track.problems)
    lost = plan([message], [0.5], load_robot(ARM_URDF.replace('"base"', '"floating_base"')))
    assert lost.counts.skipped_unresolved == 1 and not lost.geometry.motions
    with pytest.raises(ReplayError, match="ghosts=0"):
        plan([message], [0.5], load_robot(ARM_URDF), trajectory_ghosts=0)
