"""The pure joint-channel layout: axis alignment, unwrapping, quaternion continuity, exact motion composition."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apollo_blender_core.errors import KinematicsError
from apollo_blender_core.model.robot import load_robot
from apollo_blender_core.planning import joint_channels

URDF = """<robot name="probe">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <joint name="float" type="floating"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/></joint>
  <joint name="slide" type="planar"><parent link="a"/><child link="b"/><axis xyz="0 1 1"/>
    <origin xyz="0 0.3 0"/></joint>
  <joint name="wheel" type="continuous"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
    <origin xyz="0 0 0.5" rpy="0 1.0 0"/></joint>
  <joint name="lift" type="prismatic"><parent link="c"/><child link="d"/><axis xyz="0 0 -1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="tool" type="fixed"><parent link="d"/><child link="e"/><origin xyz="0 0 0.1"/></joint>
</robot>"""


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _quat_matrix(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = wxyz / np.linalg.norm(wxyz)
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    return T


def _motion(layout: joint_channels.JointLayout, row: np.ndarray) -> np.ndarray:
    """What Blender computes for the motion empty from the channel values."""
    T = np.eye(4)
    if layout.mode == "rotation":
        T = _rz(row[0])
    elif layout.mode == "translation":
        T[2, 3] = row[0]
    elif layout.mode == "planar":
        T = _rz(row[2])
        T[0, 3], T[1, 3] = row[0], row[1]
    elif layout.mode == "pose":
        T = _quat_matrix(row[3:])
        T[:3, 3] = row[:3]
    return T


@pytest.mark.parametrize("axis", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0.3, -0.4, 0.5), (1e-9, 0, -1)])
def test_axis_alignment_maps_z_onto_the_axis(axis: tuple[float, float, float]) -> None:
    A = joint_channels.axis_alignment(axis)
    np.testing.assert_allclose(A @ [0, 0, 1], np.asarray(axis) / np.linalg.norm(axis), atol=1e-12)
    np.testing.assert_allclose(A @ A.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(A) == pytest.approx(1.0)


def test_zero_axis_is_reported() -> None:
    with pytest.raises(KinematicsError, match="no direction"):
        joint_channels.axis_alignment((0, 0, 0))


def test_layout_composes_to_the_robot_kinematics() -> None:
    robot = load_robot(URDF)
    layouts = joint_channels.joint_layouts(robot)
    assert [layout.mode for layout in layouts] == ["pose", "planar", "rotation", "translation", "fixed"]
    assert layouts[2].continuous
    rng = np.random.default_rng(3)
    q = rng.uniform(-2, 2, size=(5, robot.num_dofs))
    values = joint_channels.channel_values(robot, layouts, q)
    fk = robot.fk(q)
    for k in range(len(q)):
        T_link = {robot.root_link: np.eye(4)}
        for layout in layouts:
            joint = robot.joints[layout.joint_index]
            row = values[layout.joint_index][k] if layout.mode != "fixed" else np.zeros(0)
            T_link[joint.child] = (T_link[joint.parent] @ layout.T_parent_origin @ _motion(layout, row)
                                   @ layout.T_motion_child)
        for i, name in enumerate(robot.link_names):
            np.testing.assert_allclose(T_link[name], fk[k, i], atol=1e-10)


def test_unwrap_and_quaternion_continuity() -> None:
    np.testing.assert_allclose(joint_channels.unwrap_angles([3.0, -3.0]), [3.0, 2 * math.pi - 3.0])
    np.testing.assert_allclose(joint_channels.unwrap_angles([0.1], previous=4 * math.pi), [0.1 + 4 * math.pi])
    quats = np.array([[1, 0, 0, 0], [-1, 0, 0, 0], [0.0, -1, 0, 0]])
    out = joint_channels.continuous_quaternions(quats, previous=[-1, 0, 0, 0])
    assert np.all(np.einsum("ij,ij->i", out[1:], out[:-1]) >= 0)
    assert out[0, 0] == -1


def test_state_shape_is_checked() -> None:
    robot = load_robot(URDF)
    with pytest.raises(KinematicsError, match=r"num_dofs = 11"):
        joint_channels.channel_values(robot, joint_channels.joint_layouts(robot), np.zeros(3))
