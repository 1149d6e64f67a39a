"""Planned trajectories CDR -> numpy: ``trajectory_msgs/msg/JointTrajectory``, ``MultiDOFJointTrajectory`` and
MoveIt's ``moveit_msgs/msg/DisplayTrajectory`` / ``DisplayRobotState``.

A trajectory is a plan, timed from its start (``times_from_start_ns``), not a recording: the session's merged
:class:`~apollo_blender_core.session.decode.jointstate.JointTrajectory` is what the robot did, keyed by log time.
Multi-DOF joints (a mobile base's planar or floating joint) move by a transform per point: ``translations``
(T, m, 3) and ``rotations`` (T, m, 4) xyzw, or :attr:`MultiDOFTrajectory.T_parent_joint` (T, m, 4, 4).

Of a ``moveit_msgs/RobotState`` the joint state and the multi-DOF joint state are read; its attached collision
objects and ``is_diff`` (which follow them) are not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.model.transforms import pose_matrices
from apollo_blender_core.session.decode.cdr_cursor import CdrCursor

JOINT_TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"
MULTI_DOF_TRAJECTORY_TYPE = "trajectory_msgs/msg/MultiDOFJointTrajectory"
DISPLAY_TRAJECTORY_TYPE = "moveit_msgs/msg/DisplayTrajectory"
DISPLAY_ROBOT_STATE_TYPE = "moveit_msgs/msg/DisplayRobotState"


@dataclass(frozen=True)
class JointTrajectoryMsg:
    """A planned joint trajectory of T points over n joints.

    Attributes:
        times_from_start_ns: (T,) int64.
        positions: (T, n) float64 radians/metres, or None when no point carries positions.
        velocities: (T, n) float64, or None when no point carries velocities.
    """

    frame_id: str
    stamp_ns: int
    joint_names: tuple[str, ...]
    times_from_start_ns: NDArray[np.int64]
    positions: NDArray[np.float64] | None
    velocities: NDArray[np.float64] | None

    def __len__(self) -> int:
        return int(self.times_from_start_ns.shape[0])


@dataclass(frozen=True)
class MultiDOFTrajectory:
    """A planned trajectory of T points over m multi-DOF joints: ``translations`` (T, m, 3) metres and
    ``rotations`` (T, m, 4) xyzw of each joint's child in its parent."""

    frame_id: str
    stamp_ns: int
    joint_names: tuple[str, ...]
    times_from_start_ns: NDArray[np.int64]
    translations: NDArray[np.float64]
    rotations: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.times_from_start_ns.shape[0])

    @property
    def T_parent_joint(self) -> NDArray[np.float64]:
        """(T, m, 4, 4)."""
        return pose_matrices(self.translations, self.rotations)


@dataclass(frozen=True)
class RobotTrajectory:
    """One ``moveit_msgs/RobotTrajectory``: the joint part and the multi-DOF part (often empty)."""

    joint: JointTrajectoryMsg
    multi_dof: MultiDOFTrajectory


@dataclass(frozen=True)
class RobotStateMsg:
    """The joint values of a ``moveit_msgs/RobotState``: ``positions`` (n,) per joint name; the multi-DOF joints'
    ``translations`` (m, 3) and ``rotations`` (m, 4) xyzw."""

    joint_names: tuple[str, ...]
    positions: NDArray[np.float64]
    multi_dof_joint_names: tuple[str, ...]
    translations: NDArray[np.float64]
    rotations: NDArray[np.float64]

    @property
    def T_parent_joint(self) -> NDArray[np.float64]:
        """(m, 4, 4) of the multi-DOF joints."""
        return pose_matrices(self.translations, self.rotations)


@dataclass(frozen=True)
class DisplayTrajectory:
    """What MoveIt publishes on ``/display_planned_path``: the robot's model name, one or more trajectories to
    play one after the other, and the state they start from."""

    model_id: str
    trajectories: tuple[RobotTrajectory, ...]
    trajectory_start: RobotStateMsg


def _per_point(cur: CdrCursor, rows: list[NDArray[np.float64]], joints: int, what: str
               ) -> NDArray[np.float64] | None:
    """(T, joints) of one per-point sequence, or None when every point leaves it empty."""
    counts = {row.size for row in rows}
    if counts <= {0}:
        return None
    if counts != {joints}:
        bad = next(i for i, row in enumerate(rows) if row.size != joints)
        cur.fail(f"point {bad} has {rows[bad].size} {what} for {joints} joints")
    return np.stack(rows)


def _joint_trajectory(cur: CdrCursor) -> JointTrajectoryMsg:
    frame_id, stamp_ns = cur.header()
    names = tuple(cur.strings())
    n = cur.count(24)  # a point is at least four empty sequences and a Duration
    times = np.empty(n, np.int64)
    positions, velocities = [], []
    for i in range(n):
        positions.append(cur.sequence("f8"))
        velocities.append(cur.sequence("f8"))
        cur.skip(8)  # accelerations
        cur.skip(8)  # effort
        times[i] = cur.stamp_ns()
    return JointTrajectoryMsg(frame_id, stamp_ns, names, times, _per_point(cur, positions, len(names), "positions"),
                              _per_point(cur, velocities, len(names), "velocities"))


def _transforms(cur: CdrCursor, names: tuple[str, ...], where: str) -> NDArray[np.float64]:
    """A sequence of ``geometry_msgs/Transform``, one per joint name: (m, 7)."""
    m = cur.count(56)
    if m != len(names):
        cur.fail(f"{where} has {m} transforms for {len(names)} multi-DOF joints")
    return cur.poses(m)


def _multi_dof_trajectory(cur: CdrCursor) -> MultiDOFTrajectory:
    frame_id, stamp_ns = cur.header()
    names = tuple(cur.strings())
    n = cur.count(20)
    times = np.empty(n, np.int64)
    poses = np.empty((n, len(names), 7))
    for i in range(n):
        poses[i] = _transforms(cur, names, f"point {i}")
        cur.skip(48)  # velocities (Twist)
        cur.skip(48)  # accelerations
        times[i] = cur.stamp_ns()
    return MultiDOFTrajectory(frame_id, stamp_ns, names, times, poses[..., :3].copy(), poses[..., 3:].copy())


def _robot_state(cur: CdrCursor) -> RobotStateMsg:
    cur.header()  # joint_state
    names = tuple(cur.strings())
    positions = cur.sequence("f8")
    if positions.size != len(names):
        cur.fail(f"the robot state has {positions.size} positions for {len(names)} joints")
    cur.skip(8)  # velocity
    cur.skip(8)  # effort
    cur.header()  # multi_dof_joint_state
    dof_names = tuple(cur.strings())
    poses = _transforms(cur, dof_names, "the multi-DOF joint state")
    return RobotStateMsg(names, positions, dof_names, poses[:, :3], poses[:, 3:])


def decode_joint_trajectory(data: bytes) -> JointTrajectoryMsg:
    """Decode one ``trajectory_msgs/JointTrajectory`` CDR message.

    Raises:
        MalformedMessageError: truncated bytes, or a point whose positions (velocities) do not match the joint names
            while other points have them.
    """
    return _joint_trajectory(CdrCursor(data, JOINT_TRAJECTORY_TYPE))


def decode_multi_dof_trajectory(data: bytes) -> MultiDOFTrajectory:
    """Decode one ``trajectory_msgs/MultiDOFJointTrajectory`` CDR message (one transform per joint and point)."""
    return _multi_dof_trajectory(CdrCursor(data, MULTI_DOF_TRAJECTORY_TYPE))


def decode_display_trajectory(data: bytes) -> DisplayTrajectory:
    """Decode one ``moveit_msgs/DisplayTrajectory`` CDR message (raises MalformedMessageError on bad bytes)."""
    cur = CdrCursor(data, DISPLAY_TRAJECTORY_TYPE)
    model_id = cur.string()
    trajectories = tuple(RobotTrajectory(_joint_trajectory(cur), _multi_dof_trajectory(cur))
                         for _ in range(cur.count(40)))
    return DisplayTrajectory(model_id, trajectories, _robot_state(cur))


def decode_display_robot_state(data: bytes) -> RobotStateMsg:
    """Decode the state of one ``moveit_msgs/DisplayRobotState`` CDR message (highlights and ``hide`` not read)."""
    return _robot_state(CdrCursor(data, DISPLAY_ROBOT_STATE_TYPE))


DECODERS = {
    JOINT_TRAJECTORY_TYPE: decode_joint_trajectory,
    MULTI_DOF_TRAJECTORY_TYPE: decode_multi_dof_trajectory,
    DISPLAY_TRAJECTORY_TYPE: decode_display_trajectory,
    DISPLAY_ROBOT_STATE_TYPE: decode_display_robot_state,
}
