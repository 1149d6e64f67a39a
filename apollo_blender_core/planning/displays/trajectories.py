"""Planned motion: ``moveit_msgs/DisplayTrajectory`` and ``trajectory_msgs/JointTrajectory`` -> ghosts of the
robot along the plan, coloured along a gradient, and optionally a translucent robot playing it (pure).

States. Each message becomes ``states (T, num_dofs)`` of the given robot model. Joint names are matched with
``Robot.match_joint_names``; a DisplayTrajectory starts from its ``trajectory_start`` and plays its trajectories one
after the other, each point keeping the values the points before set for joints it does not name. Multi-DOF
joints: one that is a floating or planar joint of the robot sets its degrees of freedom; one that is not (MoveIt's
virtual joint of a mobile base) is the base pose, ``T_world_base = T_world_frame @ transform`` with ``frame`` the
first frame id of the message's multi-DOF trajectories (the fixed frame when none has one); the start state's
transform holds until the trajectory moves it. Without one the robot's root link is posed with TF
at the message's header stamp (its log time for a DisplayTrajectory, which has no header).

Versions. A new plan replaces the one before (RViz's trajectory display shows the latest); at most ``max_versions``
plans are kept, picked evenly through the replay. Ghosts: ``ghosts`` waypoints picked evenly by index, first and
last included, coloured from ``EARLY_COLOR`` to ``LATE_COLOR`` (linear RGB). The animation plays the plan from the
frame the message arrives on at the replay's speed, then holds the last state until the next plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.kinematics import planar_basis
from apollo_blender_core.model.transforms import matrix_to_rpy
from apollo_blender_core.planning.displays.maps import evenly_picked, keep_versions
from apollo_blender_core.planning.displays.model import (
    DisplayContext,
    DisplayCounts,
    DisplayTrack,
    PlanDisplay,
    report_unresolved,
)
from apollo_blender_core.session.decode.trajectory import (
    DISPLAY_TRAJECTORY_TYPE,
    JOINT_TRAJECTORY_TYPE,
    JointTrajectoryMsg,
    MultiDOFTrajectory,
)
from apollo_blender_core.session.display_reading import DisplayMessages

TRAJECTORY_KIND = "trajectory"
EARLY_COLOR = (0.1, 0.35, 0.95, 1.0)
LATE_COLOR = (0.95, 0.3, 0.1, 1.0)


@dataclass(frozen=True)
class PlannedMotion:
    """One plan, shown on ``start_frame <= f < end_frame``.

    Attributes:
        times_from_start_ns: (T,) int64 time of each point from the plan's start.
        states: (T, num_dofs) the robot's state at each point.
        T_world_base: (T, 4, 4) the robot root's pose in the fixed frame at each point.
        ghost_points: (K,) indices of the points drawn as ghosts; ghost_colors: (K, 4) their linear RGBA.
        animation_frames: (T,) float Blender frame each point is reached on when the plan is played.
    """

    start_frame: int
    end_frame: int
    times_from_start_ns: NDArray[np.int64]
    states: NDArray[np.float64]
    T_world_base: NDArray[np.float64]
    ghost_points: NDArray[np.int64]
    ghost_colors: NDArray[np.float64]
    animation_frames: NDArray[np.float64]


@dataclass(frozen=True)
class TrajectoryGeometry:
    """The plans of one topic for ``robot`` (a ``Robot``); ``animate``: also play each with a robot of
    ``animation_alpha``."""

    robot: Any
    motions: tuple[PlannedMotion, ...]
    animate: bool
    animation_alpha: float


def ghost_colors(count: int, early: ArrayLike = EARLY_COLOR, late: ArrayLike = LATE_COLOR) -> NDArray[np.float64]:
    """(count, 4) linear RGBA evenly from ``early`` to ``late`` (linear RGBA; default :data:`EARLY_COLOR` to
    :data:`LATE_COLOR`), interpolated linearly."""
    t = np.linspace(0.0, 1.0, count)[:, None] if count > 1 else np.zeros((count, 1))
    colors: NDArray[np.float64] = (1 - t) * np.asarray(early, np.float64) + t * np.asarray(late, np.float64)
    return colors


def ghost_points(n_points: int, ghosts: int) -> NDArray[np.int64]:
    """Indices of ``ghosts`` points picked evenly from ``n_points`` (all when fewer), first and last included."""
    return evenly_picked(n_points, ghosts)


def _multi_dof_dofs(joint: Any, T: NDArray[np.float64]) -> tuple[list[int], NDArray[np.float64]]:
    """(DoF indices, values (T, k)) of a floating or planar robot joint moved by ``T (T, 4, 4)``."""
    if joint.type == "floating":
        return list(joint.dof_indices), np.concatenate([T[:, :3, 3], matrix_to_rpy(T[:, :3, :3])], axis=1)
    u, v = planar_basis(joint.axis)
    turned = T[:, :3, :3] @ u
    values = np.stack([T[:, :3, 3] @ u, T[:, :3, 3] @ v, np.arctan2(turned @ v, turned @ u)], axis=1)
    return list(joint.dof_indices), values


class _PlanBuilder:
    """Turns one message into points (states, base poses in the multi-DOF frames, times); reports name issues."""

    def __init__(self, robot: Any, problems: list[str], topic: str) -> None:
        self.robot = robot
        self.problems = problems
        self.topic = topic
        self.reported: set[str] = set()

    def _report(self, names: list[str]) -> None:
        new = [n for n in names if n not in self.reported]
        if new:
            self.reported.update(new)
            self.problems.append(f"{self.topic}: robot {self.robot.name!r} has no joints {new}; their planned "
                                 "values are ignored")

    def set_joints(self, q: NDArray[np.float64], names: tuple[str, ...], values: NDArray[np.float64]) -> None:
        indices, unknown = self.robot.match_joint_names(list(names))
        self._report(unknown)
        known = indices >= 0
        q[:, indices[known]] = values[:, known]

    def set_multi_dof(self, q: NDArray[np.float64], base: NDArray[np.float64], names: tuple[str, ...],
                      T: NDArray[np.float64]) -> None:
        """Set the robot's multi-DOF joints from ``T (points, m, 4, 4)``; the first other joint sets ``base``."""
        based = False
        for k, name in enumerate(names):
            joint = next((j for j in self.robot.joints if j.name == name and j.type in ("floating", "planar")),
                         None)
            if joint is not None:
                dofs, values = _multi_dof_dofs(joint, T[:, k])
                q[:, dofs] = values
            elif not based:
                base[:] = T[:, k]
                based = True
            else:
                self._report([name])

    def points(self, message: Any) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], str | None]:
        """(times (T,), states (T, n), T_frame_base (T, 4, 4), the frame of the multi-DOF base; None without
        one, then T_frame_base is NaN)."""
        robot = self.robot
        if isinstance(message, JointTrajectoryMsg):
            start_q = robot.zero_configuration()
            segments = [(message, None)]
            start_base = np.full((4, 4), np.nan)
            frame = None
        else:
            state = message.trajectory_start
            start_q = robot.zero_configuration()[None].copy()
            self.set_joints(start_q, state.joint_names, state.positions[None])
            start_base = np.full((1, 4, 4), np.nan)
            if state.multi_dof_joint_names:
                self.set_multi_dof(start_q, start_base, state.multi_dof_joint_names, state.T_parent_joint[None])
            start_q, start_base = start_q[0], start_base[0]
            frame = next((t.multi_dof.frame_id for t in message.trajectories if t.multi_dof.frame_id), None)
            segments = [(t.joint, t.multi_dof) for t in message.trajectories]
        times, states, bases = [], [], []
        offset, q_last, base_last = 0, start_q, start_base
        for joint_part, dof_part in segments:
            n = max(len(joint_part), len(dof_part) if dof_part is not None else 0)
            if n == 0:
                continue
            q = np.repeat(q_last[None], n, axis=0)
            base = np.repeat(base_last[None], n, axis=0)
            timing = joint_part if len(joint_part) == n or dof_part is None else dof_part
            t = timing.times_from_start_ns
            if len(joint_part) == n and joint_part.positions is not None:
                self.set_joints(q, joint_part.joint_names, joint_part.positions)
            if isinstance(dof_part, MultiDOFTrajectory) and len(dof_part) == n and dof_part.joint_names:
                self.set_multi_dof(q, base, dof_part.joint_names, dof_part.T_parent_joint)
            times.append(offset + np.asarray(t, np.int64))
            states.append(q)
            bases.append(base)
            offset, q_last, base_last = int(times[-1][-1]), q[-1], base[-1]
        if not times:
            return np.zeros(0, np.int64), np.zeros((0, robot.num_dofs)), np.zeros((0, 4, 4)), None
        T_frame_base = np.concatenate(bases)
        posed = np.isfinite(T_frame_base).all(axis=(1, 2))
        if not posed.any():
            return np.concatenate(times), np.concatenate(states), T_frame_base, None
        T_frame_base[~posed] = T_frame_base[np.flatnonzero(posed)[0]]  # points before the first base pose
        return np.concatenate(times), np.concatenate(states), T_frame_base, frame or ""


def plan_trajectories(messages: DisplayMessages, context: DisplayContext, robot: Any, *, ghosts: int = 8,
                      max_versions: int = 16, animate: bool = False, animation_alpha: float = 0.4) -> DisplayTrack:
    """One topic of DisplayTrajectory or JointTrajectory messages (``session.decode.trajectory``) drawn with
    ``robot`` -> a ``trajectory`` track (geometry None without a robot)."""
    if int(ghosts) < 1 or int(max_versions) < 1:
        raise ReplayError(f"trajectory display: ghosts={ghosts!r} and max_versions={max_versions!r} must be >= 1")
    if not 0.0 <= animation_alpha <= 1.0:
        raise ReplayError(f"trajectory display: animation_alpha={animation_alpha!r} must be within 0..1")
    counts = DisplayCounts(messages=len(messages.messages))
    problems: list[str] = []
    if robot is None:
        problems.append(f"{messages.topic}: planned trajectories need the robot model; none was given, so they are "
                        "not shown")
        return DisplayTrack(messages.topic, messages.msgtype, TRAJECTORY_KIND, None, counts, problems)
    builder = _PlanBuilder(robot, problems, messages.topic)
    shown = context.shown_messages(messages.log_times_ns)
    plans, log_times, unresolved = [], [], set()
    for i in shown:
        message, log_ns = messages.messages[int(i)], np.int64(messages.log_times_ns[int(i)])
        times, states, T_frame_base, frame = builder.points(message)
        if times.size == 0:
            continue
        stamp = message.stamp_ns if isinstance(message, JointTrajectoryMsg) else 0
        pose_stamp = context.pose_stamps_ns(np.array([stamp]), np.array([log_ns]))
        if frame is None:
            T_world_base = np.repeat(context.transforms([robot.root_link], pose_stamp), times.size, axis=0)
            source = robot.root_link
        else:
            T_world_base = context.transforms([frame], pose_stamp)[0] @ T_frame_base
            source = frame or context.fixed_frame
        if not np.isfinite(T_world_base).all():
            unresolved.add(source)
            counts.skipped_unresolved += 1
            continue
        plans.append((times, states, T_world_base))
        log_times.append(log_ns)
    report_unresolved(problems, messages.topic, unresolved, context.fixed_frame, counts.skipped_unresolved)
    arrival = np.array(log_times, np.int64)
    first, stop = context.spans(arrival)
    picked, version_first, version_stop = keep_versions(first, stop, np.zeros(len(plans), bool), int(max_versions))
    if picked.size < len(plans):
        problems.append(f"{messages.topic}: {len(plans)} plans; {picked.size} of them (evenly through the replay) "
                        "are shown, each until the next one shown")
    starts, ends = context.blender_frames(version_first, version_stop)
    stamps, numbers = context.frame_stamps_ns, context.frame_numbers
    span_ns = float(stamps[-1] - stamps[0]) if stamps.size else 0.0
    frames_per_ns = float(numbers[-1] - numbers[0]) / span_ns if span_ns > 0 else 30e-9
    motions = []
    for k, s, e in zip(picked, starts, ends, strict=True):
        times, states, T_world_base = plans[int(k)]
        points = ghost_points(times.size, int(ghosts))
        motions.append(PlannedMotion(int(s), int(e), times, states, T_world_base, points, ghost_colors(points.size),
                                     _increasing(s + times * frames_per_ns)))
    counts.kept = len(motions)
    geometry = TrajectoryGeometry(robot, tuple(motions), bool(animate), float(animation_alpha))
    return DisplayTrack(messages.topic, messages.msgtype, TRAJECTORY_KIND, geometry, counts, problems)


def _increasing(frames: NDArray[np.float64], step: float = 1e-3) -> NDArray[np.float64]:
    """``frames`` made to increase by at least ``step`` (a plan's segments share their boundary time, and Blender
    keys need increasing frames)."""
    ramp = step * np.arange(frames.size)
    out: NDArray[np.float64] = np.maximum.accumulate(frames - ramp) + ramp
    return out


def plan_trajectory_topic(messages: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """The registered planner: drawn with ``context.robot`` and the options' ghosts, versions and animation."""
    options = context.options.for_topic(messages.topic)
    return plan_trajectories(messages, context, context.robot, ghosts=options.trajectory_ghosts,
                             max_versions=options.max_versions, animate=options.animate_trajectory)


PLANNERS: dict[str, PlanDisplay] = {DISPLAY_TRAJECTORY_TYPE: plan_trajectory_topic,
                                    JOINT_TRAJECTORY_TYPE: plan_trajectory_topic}
