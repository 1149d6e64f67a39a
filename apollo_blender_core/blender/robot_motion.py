"""Posing and keyframing of :class:`~apollo_blender_core.blender.robot_objects.ChainBlender`: joint states (exact or in
bulk over many frames) and the base pose.

Joint channels come from the pure layout maths (:mod:`apollo_blender_core.planning.joint_channels`): one F-curve
per DoF on its motion empty, continuous joints unwrapped and quaternions hemisphere-continuous, also across the key
written before.
"""

from __future__ import annotations

import itertools
import struct
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender import animation, compat
from apollo_blender_core.errors import KinematicsError, ReplayError
from apollo_blender_core.model.transforms import continuous_quaternions, matrix_to_quaternion_wxyz
from apollo_blender_core.planning import joint_channels


def float_rows(values: ArrayLike, what: str) -> np.ndarray:
    """``values`` as a float64 array (``KinematicsError`` naming ``what`` when they are not numbers).

    A list (or tuple) of equally long lists or tuples of numbers, a trajectory as printed, is packed row by row with
    one ``struct`` format, about twice as fast as ``np.asarray``'s walk of nested sequences.
    """
    if isinstance(values, list | tuple) and values and isinstance(values[0], list | tuple) and values[0]:
        pack = struct.Struct(f"{len(values[0])}d").pack
        try:
            packed = bytearray().join(itertools.starmap(pack, values))
        except (struct.error, TypeError):  # ragged rows or not plain numbers: np.asarray below says what is wrong
            pass
        else:
            return np.frombuffer(packed, dtype=np.float64).reshape(len(values), -1)
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{what} must be numbers, one row of num_dofs per state ({exc})") from None


class MotionSetters:
    """Mixed into ChainBlender, which builds the motion empties and holds the robot and its joint layouts."""

    robot: Any
    name: str
    root_object: Any
    _layouts: list[joint_channels.JointLayout]
    _motion_objects: dict[int, Any]
    _q: np.ndarray
    _chain_state: Any

    @property
    def state(self) -> np.ndarray:
        """The state last set with :meth:`set_state`, in the robot model's DoFs ``(robot.num_dofs,)``."""
        return self._q.copy()

    def _robot_states(self, q: ArrayLike) -> np.ndarray:
        """States in the robot model's DoFs; a URDD chain whose state vector is longer (mimic joints owning DoFs,
        older URDDs) is converted with ``chain.robot_q``."""
        states = float_rows(q, f"states of robot {self.name!r}")
        chain = self._chain_state
        if chain is not None and states.ndim >= 1 and states.shape[-1] == int(chain.num_dofs):
            return np.asarray(chain.robot_q(states), dtype=np.float64)
        return states

    def set_state(self, q: ArrayLike) -> None:
        """Pose the robot at ``q (num_dofs,)`` (not keyed; see :meth:`keyframe_state`)."""
        q = self._robot_states(q)
        table = joint_channels.channel_table(self.robot, self._layouts, q)
        self._q = np.asarray(q, dtype=np.float64).reshape(-1).copy()
        for layout, block in joint_channels.channel_blocks(self._layouts):
            motion = self._motion_objects[layout.joint_index]
            for (path, index), value in zip(layout.channels, table[0, block].tolist(), strict=True):
                getattr(motion, path)[index] = value

    def keyframe_state(self, frame: float, q: ArrayLike | None = None, *, interpolation: str = "LINEAR") -> None:
        """Key the current state (or ``q``) at ``frame``."""
        state = self._q if q is None else q
        self.keyframe_trajectory([frame], np.asarray(state, dtype=np.float64).reshape(1, -1),
                                 interpolation=interpolation)

    def keyframe_discrete_trajectory(self, states: ArrayLike, frame_stride: float = 1, start_frame: float = 1, *,
                                     interpolation: str = "LINEAR") -> np.ndarray:
        """Key ``states (n, num_dofs)`` at ``start_frame, start_frame + frame_stride, ...``; returns the frames."""
        q = float_rows(states, f"states of robot {self.name!r}")
        if q.ndim != 2:
            raise KinematicsError(f"states must be (n, num_dofs) for robot {self.name!r}, got shape {q.shape}")
        if not frame_stride > 0:
            raise ReplayError(f"frame_stride must be positive, got {frame_stride!r}")
        frames = float(start_frame) + float(frame_stride) * np.arange(q.shape[0], dtype=np.float64)
        self.keyframe_trajectory(frames, q, interpolation=interpolation)
        return frames

    def keyframe_trajectory(self, frames: ArrayLike, states: ArrayLike, *, interpolation: str = "LINEAR") -> None:
        """Key ``states (n, num_dofs)`` at ``frames (n,)`` (any increasing frames, subframes allowed), in bulk.

        Keys already in ``[min(frames), max(frames)]`` are replaced.
        """
        frames_arr = np.asarray(frames, dtype=np.float64).reshape(-1)
        q = self._robot_states(states)
        if q.ndim != 2 or q.shape[0] != frames_arr.size:
            raise ReplayError(f"keyframing robot {self.name!r}: {frames_arr.size} frames need states of shape "
                              f"({frames_arr.size}, {self.robot.num_dofs}), got {q.shape}")
        if frames_arr.size > 1 and np.any(np.diff(frames_arr) <= 0):
            raise ReplayError(f"keyframing robot {self.name!r}: frames must strictly increase")
        table = joint_channels.channel_table(self.robot, self._layouts, q)
        channels: list[animation.Channel] = []
        for layout, block in joint_channels.channel_blocks(self._layouts):
            motion = self._motion_objects[layout.joint_index]
            joint_channels.make_continuous(layout, table[:, block], self._previous_row(motion, layout, frames_arr[0]))
            channels += [(motion, path, index, layout.name) for path, index in layout.channels]
        animation.keyframe_block(channels, frames_arr, table, interpolation=interpolation)

    def _previous_row(self, motion: Any, layout: joint_channels.JointLayout, frame: float) -> np.ndarray | None:
        """Channel values of the last key before ``frame`` (for unwrapping and quaternion continuity)."""
        if layout.mode == "translation" or (layout.mode == "rotation" and not layout.continuous):
            return None
        row = []
        for path, index in layout.channels:
            fcurve = compat.find_fcurve(motion, path, index)
            if fcurve is None or len(fcurve.keyframe_points) == 0:
                return None
            last = fcurve.keyframe_points[len(fcurve.keyframe_points) - 1].co
            if last[0] < frame:  # appending after the last key (frame-by-frame scripts): no need to read them all
                row.append(last[1])
                continue
            key_frames, key_values = animation.fcurve_keys(fcurve)
            before = np.nonzero(key_frames < frame)[0]
            if before.size == 0:
                return None
            row.append(key_values[before[-1]])
        return np.asarray(row)

    # -- base pose ---------------------------------------------------------------------------------------------
    def set_base_pose(self, T_world_base: ArrayLike, *, frame: float | None = None) -> None:
        """Place the robot's root at ``T_world_base (4, 4)``; with ``frame`` also key it there."""
        T = _as_poses(T_world_base, f"base pose of robot {self.name!r}")[0]
        self.root_object.location = T[:3, 3].tolist()
        self.root_object.rotation_quaternion = matrix_to_quaternion_wxyz(T[:3, :3]).tolist()
        if frame is not None:
            self.keyframe_base_poses([frame], T[None])

    def keyframe_base_poses(self, frames: ArrayLike, T_world_base: ArrayLike, *,
                            interpolation: str = "LINEAR") -> None:
        """Key the root at ``T_world_base (n, 4, 4)`` for ``frames (n,)``: location + quaternion, quaternions
        made hemisphere-continuous (also with the key before ``frames[0]``)."""
        T = _as_poses(T_world_base, f"base poses of robot {self.name!r}")
        frames_arr = np.asarray(frames, dtype=np.float64).reshape(-1)
        if frames_arr.size != T.shape[0]:
            raise ReplayError(f"base poses of robot {self.name!r}: {frames_arr.size} frames but {T.shape[0]} poses")
        previous = None
        quat_curves = [compat.find_fcurve(self.root_object, "rotation_quaternion", i) for i in range(4)]
        if all(fc is not None and len(fc.keyframe_points) for fc in quat_curves):
            rows = [animation.fcurve_keys(fc) for fc in quat_curves]
            before = np.nonzero(rows[0][0] < frames_arr.min())[0]
            if before.size:
                previous = np.array([row[1][before[-1]] for row in rows])
        wxyz = continuous_quaternions(matrix_to_quaternion_wxyz(T[:, :3, :3]), previous)
        animation.keyframe_channels(self.root_object, "location", frames_arr, T[:, :3, 3],
                                    interpolation=interpolation, group="base")
        animation.keyframe_channels(self.root_object, "rotation_quaternion", frames_arr, wxyz,
                                    interpolation=interpolation, group="base")


def _as_poses(T: ArrayLike, what: str) -> np.ndarray:
    poses = np.asarray(T, dtype=np.float64)
    if poses.shape == (4, 4):
        poses = poses[None]
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.all(np.isfinite(poses)):
        raise ReplayError(f"{what}: expected finite (4, 4) or (n, 4, 4) transforms, got shape {poses.shape}")
    return poses
