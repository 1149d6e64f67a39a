"""How a robot's joints become animation channels (pure numpy; the Blender layer only writes the arrays).

Every moving joint becomes two frames in the scene graph: a static *origin* frame ``T_parent_origin =
joint.origin @ A`` where ``A`` rotates local +Z onto the joint axis, and a *motion* frame below it that moves
along or about its local Z; the child link sits below the motion frame at ``T_motion_child = A^T``. So

    T_parent_child = joint.origin @ A @ motion_z(value) @ A^T = joint.origin @ motion_axis(value),

and each degree of freedom is one channel on one local axis, which Blender interpolates in joint space.

Channels per joint type (``(data_path, index)`` on the motion object):

- revolute, continuous (and their mimics): ``("rotation_euler", 2)``, radians; continuous joints are unwrapped
  along time so that interpolation takes the short way.
- prismatic: ``("location", 2)``, metres.
- floating: ``("location", 0..2)`` and ``("rotation_quaternion", 0..3)`` (Blender's w, x, y, z), with hemisphere
  continuity (consecutive quaternions have a non-negative dot product).
- planar: ``("location", 0)``, ``("location", 1)``, ``("rotation_euler", 2)`` in a frame whose x/y span the plane,
  when the robot's own planar motion matches that layout; otherwise the floating layout.
- fixed: no motion frame; the child sits at ``joint.origin``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import KinematicsError
from apollo_blender_core.model.transforms import continuous_quaternions, matrix_to_quaternion_wxyz, rpy_to_matrix

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot

FloatArray = NDArray[np.float64]
Channel = tuple[str, int]

ROTATION_Z: tuple[Channel, ...] = (("rotation_euler", 2),)
LOCATION_Z: tuple[Channel, ...] = (("location", 2),)
POSE_CHANNELS: tuple[Channel, ...] = tuple(("location", i) for i in range(3)) + tuple(
    ("rotation_quaternion", i) for i in range(4)
)
PLANAR_CHANNELS: tuple[Channel, ...] = (("location", 0), ("location", 1), ("rotation_euler", 2))


@dataclass(frozen=True)
class JointLayout:
    """Scene-graph layout of one joint.

    Attributes:
        joint_index: index in ``robot.joints``. name: joint name. type: URDF joint type.
        mode: ``"rotation"``, ``"translation"``, ``"pose"`` (location + quaternion), ``"planar"`` or ``"fixed"``.
        T_parent_origin: (4, 4) parent link -> origin frame (``joint.origin @ A``; for fixed joints the origin).
        T_motion_child: (4, 4) motion frame -> child link (``A^T``; identity for fixed joints).
        channels: the ``(data_path, index)`` channels of the motion frame.
        continuous: whether its angle is unwrapped over time.
    """

    joint_index: int
    name: str
    type: str
    mode: str
    T_parent_origin: FloatArray
    T_motion_child: FloatArray
    channels: tuple[Channel, ...]
    continuous: bool = False


def axis_alignment(axis: ArrayLike) -> FloatArray:
    """The smallest rotation ``A (3, 3)`` with ``A @ (0, 0, 1) = axis / |axis|``."""
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(a))
    if not np.isfinite(norm) or norm < 1e-12:
        raise KinematicsError(f"joint axis {a.tolist()} has no direction; give a non-zero axis")
    a = a / norm
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, a)
    s = float(np.linalg.norm(v))
    c = float(np.dot(z, a))
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])  # parallel, or a half turn about x
    k = v / s  # Rodrigues about k by atan2(s, c): stable near both parallel and antiparallel axes
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    A: FloatArray = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return A


def _homogeneous(R: FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = R
    return T


def joint_layouts(robot: Robot) -> list[JointLayout]:
    """The layout of every joint of ``robot``, in URDF joint order."""
    layouts: list[JointLayout] = []
    for j, joint in enumerate(robot.joints):
        origin = np.asarray(joint.origin, dtype=np.float64)
        if joint.type == "fixed":
            layouts.append(JointLayout(j, joint.name, joint.type, "fixed", origin, np.eye(4), ()))
            continue
        if joint.type in ("revolute", "continuous", "prismatic"):
            A = _homogeneous(axis_alignment(joint.axis))
            rotation = joint.type != "prismatic"
            layouts.append(JointLayout(
                j, joint.name, joint.type, "rotation" if rotation else "translation", origin @ A, A.T,
                ROTATION_Z if rotation else LOCATION_Z, continuous=joint.type == "continuous",
            ))
            continue
        if joint.type == "planar":
            layouts.append(_planar_layout(robot, j, origin))
            continue
        if joint.type == "floating":
            layouts.append(JointLayout(j, joint.name, joint.type, "pose", origin, np.eye(4), POSE_CHANNELS))
            continue
        raise KinematicsError(f"joint {joint.name!r} has unsupported type {joint.type!r}")
    return layouts


def _planar_layout(robot: Robot, j: int, origin: FloatArray) -> JointLayout:
    """Planar: x/y along the robot's own plane axes when its motion is ``Trans(x px + y py) Rot(axis, yaw)``."""
    joint = robot.joints[j]
    dofs = list(joint.dof_indices)
    q = np.zeros((3, robot.num_dofs))
    q[0, dofs[0]] = 1.0
    q[1, dofs[1]] = 1.0
    probe = np.array([0.3, -0.2, 0.7])
    q[2, dofs] = probe
    motion = robot.joint_motion(q)[:, j]
    px, py = motion[0, :3, 3], motion[1, :3, 3]
    axis = np.asarray(joint.axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    A = _homogeneous(np.stack([px, py, axis], axis=1))
    if abs(np.linalg.det(A[:3, :3]) - 1.0) < 1e-9:
        expected = A @ _planar_motion(probe) @ A.T
        if np.allclose(expected, motion[2], atol=1e-9):
            return JointLayout(j, joint.name, joint.type, "planar", origin @ A, A.T, PLANAR_CHANNELS)
    return JointLayout(j, joint.name, joint.type, "pose", origin, np.eye(4), POSE_CHANNELS)


def _planar_motion(xy_yaw: FloatArray) -> FloatArray:
    c, s = np.cos(xy_yaw[2]), np.sin(xy_yaw[2])
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3], T[1, 3] = xy_yaw[0], xy_yaw[1]
    return T


def _as_states(robot: Robot, states: ArrayLike) -> FloatArray:
    q = np.asarray(states, dtype=np.float64)
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != robot.num_dofs:
        raise KinematicsError(
            f"robot {robot.name!r} state must be (num_dofs,) or (n, num_dofs) with num_dofs = {robot.num_dofs} "
            f"({', '.join(robot.dof_names)}); got shape {np.shape(states)}"
        )
    if not np.all(np.isfinite(q)):
        raise KinematicsError(f"robot {robot.name!r} state contains NaN or inf")
    return q


def channel_blocks(layouts: list[JointLayout]) -> list[tuple[JointLayout, slice]]:
    """Each moving joint's layout with the slice of its columns in :func:`channel_table` (its channels in turn)."""
    blocks: list[tuple[JointLayout, slice]] = []
    start = 0
    for layout in layouts:
        if layout.mode != "fixed":
            blocks.append((layout, slice(start, start + len(layout.channels))))
            start += len(layout.channels)
    return blocks


def channel_table(robot: Robot, layouts: list[JointLayout], states: ArrayLike) -> FloatArray:
    """The channel values of every moving joint for ``states (n, num_dofs)`` as one table ``(n, n_channels)``:
    a column per channel, joints in layout order (see :func:`channel_blocks`), the columns of all single-DoF joints
    taken from one pass over the joint values.

    Not yet unwrapped or made hemisphere-continuous (see :func:`make_continuous`).
    """
    q = _as_states(robot, states)
    blocks = channel_blocks(layouts)
    single = [(block.start, layout.joint_index) for layout, block in blocks
              if layout.mode in ("rotation", "translation")]
    values = robot.joint_values(q) if single else None
    if values is not None and len(single) == len(blocks):  # one column per joint: no other kind to fit in
        joints = [joint for _, joint in single]
        return values if joints == list(range(values.shape[1])) else np.take(values, joints, axis=1)
    table = np.empty((q.shape[0], blocks[-1][1].stop if blocks else 0))
    if values is not None:
        columns, joints = (list(indices) for indices in zip(*single, strict=True))
        table[:, columns] = values[:, joints]
    motion = robot.joint_motion(q) if any(layout.mode == "pose" for layout, _ in blocks) else None
    for layout, block in blocks:
        joint = robot.joints[layout.joint_index]
        if layout.mode == "planar":
            table[:, block] = q[:, list(joint.dof_indices)]
        elif layout.mode == "pose":
            assert motion is not None
            if joint.type == "floating" and len(joint.dof_indices) == 6:
                xyz_rpy = q[:, list(joint.dof_indices)]
                R = rpy_to_matrix(xyz_rpy[:, 3:])
                location = xyz_rpy[:, :3]
            else:
                T = motion[:, layout.joint_index]
                R, location = T[:, :3, :3], T[:, :3, 3]
            table[:, block.start:block.start + 3] = location
            table[:, block.start + 3:block.stop] = matrix_to_quaternion_wxyz(R).reshape(-1, 4)
    return table


def channel_values(robot: Robot, layouts: list[JointLayout], states: ArrayLike) -> dict[int, FloatArray]:
    """Per moving joint (by joint index), the ``(n, len(channels))`` channel values for ``states (n, num_dofs)``:
    :func:`channel_table` by joint."""
    table = channel_table(robot, layouts, states)
    return {layout.joint_index: table[:, block] for layout, block in channel_blocks(layouts)}


def unwrap_angles(angles: ArrayLike, previous: float | None = None) -> FloatArray:
    """Unwrap ``angles (n,)`` (radians) along time; with ``previous`` (the key before them) start next to it."""
    a = np.unwrap(np.asarray(angles, dtype=np.float64).reshape(-1))
    if previous is not None and a.size:
        a = a + 2.0 * np.pi * np.round((previous - a[0]) / (2.0 * np.pi))
    return a


def make_continuous(layout: JointLayout, values: FloatArray, previous: FloatArray | None = None) -> None:
    """Make one joint's ``values (n, len(channels))`` (its columns of :func:`channel_table`) continuous in time, in
    place: continuous angles unwrapped, planar yaw unwrapped, quaternions hemisphere-continuous; ``previous`` is
    the channel row keyed just before, if any."""
    if layout.mode == "rotation" and layout.continuous:
        values[:, 0] = unwrap_angles(values[:, 0], None if previous is None else float(previous[0]))
    elif layout.mode == "planar":
        values[:, 2] = unwrap_angles(values[:, 2], None if previous is None else float(previous[2]))
    elif layout.mode == "pose":
        values[:, 3:] = continuous_quaternions(values[:, 3:], None if previous is None else previous[3:])
