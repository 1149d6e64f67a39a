"""JointTrajectory, MultiDOFJointTrajectory, DisplayTrajectory and DisplayRobotState decoding against rosbags'
deserialize_cdr of the same bytes (MoveIt's types registered from their message text)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_messages import (
    ARM,
    STORE,
    T,
    cdr,
    display_trajectory,
    joint_trajectory,
    multi_dof_trajectory,
    random_poses,
    reference_matrices,
    robot_state,
)

from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.moveit_types import MOVEIT_DEFINITIONS
from apollo_blender_core.session.decode.trajectory import (
    DISPLAY_ROBOT_STATE_TYPE,
    DISPLAY_TRAJECTORY_TYPE,
    JOINT_TRAJECTORY_TYPE,
    MULTI_DOF_TRAJECTORY_TYPE,
    JointTrajectoryMsg,
    MultiDOFTrajectory,
    decode_display_robot_state,
    decode_display_trajectory,
    decode_joint_trajectory,
    decode_multi_dof_trajectory,
)

ENDIANS = pytest.mark.parametrize("little", [True, False], ids=["CDR LE", "CDR BE"])


def ns(duration: Any) -> int:
    return int(duration.sec) * 1_000_000_000 + int(duration.nanosec)


def transforms_of(items: Any) -> np.ndarray:
    return np.array([[t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y, t.rotation.z,
                      t.rotation.w] for t in items]).reshape(-1, 7)


def check_joint(got: JointTrajectoryMsg, msg: Any) -> None:
    assert got.joint_names == tuple(msg.joint_names)
    assert got.times_from_start_ns.tolist() == [ns(p.time_from_start) for p in msg.points]
    for name, rows in (("positions", [p.positions for p in msg.points]),
                       ("velocities", [p.velocities for p in msg.points])):
        values = getattr(got, name)
        if all(len(r) == 0 for r in rows):
            assert values is None, name
        else:
            np.testing.assert_array_equal(values, np.array(rows), err_msg=name)


def check_multi_dof(got: MultiDOFTrajectory, msg: Any) -> None:
    assert got.joint_names == tuple(msg.joint_names) and len(got) == len(msg.points)
    assert got.times_from_start_ns.tolist() == [ns(p.time_from_start) for p in msg.points]
    expected = np.array([transforms_of(p.transforms) for p in msg.points]).reshape(len(msg.points),
                                                                                    len(msg.joint_names), 7)
    np.testing.assert_array_equal(got.translations, expected[..., :3])
    np.testing.assert_array_equal(got.rotations, expected[..., 3:])
    np.testing.assert_allclose(got.T_parent_joint, reference_matrices(expected), atol=1e-12)


@ENDIANS
@pytest.mark.parametrize("with_velocities", [True, False])
def test_joint_trajectory(little: bool, with_velocities: bool) -> None:
    rng = np.random.default_rng(0)
    positions = rng.uniform(-3, 3, (5, 3)).tolist()
    velocities = rng.normal(size=(5, 3)).tolist() if with_velocities else [[]] * 5
    times = [0, 100, 1_000_000_000, 1_999_999_999, 3_000_000_000]
    data = cdr(joint_trajectory(ARM, times, positions, velocities), JOINT_TRAJECTORY_TYPE, little_endian=little)
    got = decode_joint_trajectory(data)
    check_joint(got, STORE.deserialize_cdr(data, JOINT_TRAJECTORY_TYPE))
    assert len(got) == 5 and (got.velocities is not None) == with_velocities
    assert got.positions is not None and got.positions.shape == (5, 3)


def test_joint_trajectory_without_positions_and_with_ragged_points() -> None:
    got = decode_joint_trajectory(cdr(joint_trajectory(ARM, [0, 5], [[], []], [[1, 2, 3], [4, 5, 6]]),
                                      JOINT_TRAJECTORY_TYPE))
    assert got.positions is None and got.velocities is not None
    ragged = cdr(joint_trajectory(ARM, [0, 5, 9], [[1, 2, 3], [1, 2], [1, 2, 3]], [[]] * 3), JOINT_TRAJECTORY_TYPE)
    with pytest.raises(MalformedMessageError, match="JointTrajectory: point 1 has 2 positions for 3 joints"):
        decode_joint_trajectory(ragged)


@ENDIANS
def test_multi_dof_trajectory(little: bool) -> None:
    poses = random_poses(np.random.default_rng(1), 8).reshape(4, 2, 7)
    data = cdr(multi_dof_trajectory(["base", "arm_mount"], [0, 1, 2, 3], poses), MULTI_DOF_TRAJECTORY_TYPE,
               little_endian=little)
    got = decode_multi_dof_trajectory(data)
    check_multi_dof(got, STORE.deserialize_cdr(data, MULTI_DOF_TRAJECTORY_TYPE))
    assert got.T_parent_joint.shape == (4, 2, 4, 4)


def test_multi_dof_trajectory_transform_count_mismatch() -> None:
    data = cdr(multi_dof_trajectory(["base", "other"], [0], random_poses(np.random.default_rng(2), 1)[None]),
               MULTI_DOF_TRAJECTORY_TYPE)
    with pytest.raises(MalformedMessageError, match="point 0 has 1 transforms for 2 multi-DOF joints"):
        decode_multi_dof_trajectory(data)


@ENDIANS
def test_display_trajectory(little: bool) -> None:
    data = cdr(display_trajectory(np.random.default_rng(3)), DISPLAY_TRAJECTORY_TYPE, little_endian=little)
    got = decode_display_trajectory(data)
    msg = STORE.deserialize_cdr(data, DISPLAY_TRAJECTORY_TYPE)
    assert got.model_id == "panda" and len(got.trajectories) == len(msg.trajectory) == 2
    for ours, theirs in zip(got.trajectories, msg.trajectory, strict=True):
        check_joint(ours.joint, theirs.joint_trajectory)
        check_multi_dof(ours.multi_dof, theirs.multi_dof_joint_trajectory)
    assert got.trajectories[0].multi_dof.translations.shape == (0, 0, 3)
    assert got.trajectories[1].multi_dof.joint_names == ("virtual_joint",)
    assert got.trajectories[1].multi_dof.T_parent_joint.shape == (3, 1, 4, 4)
    start, theirs = got.trajectory_start, msg.trajectory_start
    assert start.joint_names == tuple(ARM)
    np.testing.assert_array_equal(start.positions, theirs.joint_state.position)
    assert start.multi_dof_joint_names == ("virtual_joint",)
    base = transforms_of(theirs.multi_dof_joint_state.transforms)
    np.testing.assert_array_equal(np.concatenate([start.translations, start.rotations], axis=1), base)
    np.testing.assert_allclose(start.T_parent_joint, reference_matrices(base), atol=1e-12)
    assert len(theirs.attached_collision_objects) == 1  # the bytes skipped over


@ENDIANS
def test_display_robot_state(little: bool) -> None:
    state = robot_state(ARM, [0.5, -0.25, 1.0], ["base"], random_poses(np.random.default_rng(4), 1))
    msg = T["moveit_msgs/msg/DisplayRobotState"](state=state, highlight_links=[], hide=True)
    got = decode_display_robot_state(cdr(msg, DISPLAY_ROBOT_STATE_TYPE, little_endian=little))
    assert got.joint_names == tuple(ARM) and got.positions.tolist() == [0.5, -0.25, 1.0]
    np.testing.assert_array_equal(np.concatenate([got.translations, got.rotations], axis=1),
                                  transforms_of(state.multi_dof_joint_state.transforms))


def test_robot_state_position_count_mismatch() -> None:
    msg = T["moveit_msgs/msg/DisplayRobotState"](state=robot_state(ARM, [0.5], [], np.zeros((0, 7))),
                                                 highlight_links=[], hide=False)
    with pytest.raises(MalformedMessageError, match="the robot state has 1 positions for 3 joints"):
        decode_display_robot_state(cdr(msg, DISPLAY_ROBOT_STATE_TYPE))


def test_moveit_definitions_cover_display_trajectory() -> None:
    """Every type DisplayTrajectory names is in the store built from the definitions, down to standard types."""
    todo, seen = ["moveit_msgs/msg/DisplayTrajectory", "moveit_msgs/msg/DisplayRobotState"], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for _, (nodetype, desc) in STORE.fielddefs[name][1]:
            inner = desc[0] if nodetype in (3, 4) else (nodetype, desc)
            if inner[0] == 2:
                todo.append(inner[1])
    assert {n for n in seen if n.startswith(("moveit_msgs/", "object_recognition_msgs/"))} == set(MOVEIT_DEFINITIONS)
