"""The pure joint-channel layout: axis alignment, unwrapping, quaternion continuity, exact motion composition."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from support.robots import JOINT_ZOO_URDF

from apollo_blender_core.errors import KinematicsError
from apollo_blender_core.planning import joint_channels
from apollo_blender_core.urdd.robots import load_robot


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _quat_matrix(wxyz: np.ndarray) -> np.ndarray:
    """(4, 4) rotation of a Blender-order quaternion, by scipy (an independent reference)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(wxyz)[[1, 2, 3, 0]]).as_matrix()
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
    robot = load_robot(JOINT_ZOO_URDF)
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
    robot = load_robot(JOINT_ZOO_URDF)
    with pytest.raises(KinematicsError, match=r"num_dofs = 11"):
        joint_channels.channel_values(robot, joint_channels.joint_layouts(robot), np.zeros(3))


MIMIC_URDF = """<robot name="mimic">
  <link name="base"/><link name="a"/><link name="f"/><link name="b"/><link name="c"/>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="jf" type="fixed"><parent link="a"/><child link="f"/><origin xyz="0 0 0.1"/></joint>
  <joint name="jb" type="revolute"><parent link="f"/><child link="b"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/><mimic joint="ja" multiplier="-2" offset="0.5"/></joint>
  <joint name="jc" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def test_channel_table_holds_every_single_dof_joint_value_in_layout_order() -> None:
    robot = load_robot(MIMIC_URDF)
    layouts = joint_channels.joint_layouts(robot)
    blocks = joint_channels.channel_blocks(layouts)
    assert [(layout.name, block) for layout, block in blocks] == [("ja", slice(0, 1)), ("jb", slice(1, 2)),
                                                                   ("jc", slice(2, 3))]
    q = np.random.default_rng(5).uniform(-1, 1, size=(6, robot.num_dofs))
    states = q.copy()
    table = joint_channels.channel_table(robot, layouts, states)
    np.testing.assert_allclose(table, np.stack([q[:, 0], -2 * q[:, 0] + 0.5, q[:, 1]], axis=1), atol=1e-15)
    table[:] = 0.0  # a fresh array: the states stay as they were
    np.testing.assert_array_equal(states, q)


def test_make_continuous_unwraps_and_flips_in_place() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    layouts = joint_channels.joint_layouts(robot)
    spin = robot.dof_index("spin")
    q = np.zeros((3, robot.num_dofs))
    q[:, spin] = [3.0, -3.0, -2.9]
    table = joint_channels.channel_table(robot, layouts, q)
    blocks = {layout.name: (layout, block) for layout, block in joint_channels.channel_blocks(layouts)}
    layout, block = blocks["spin"]
    joint_channels.make_continuous(layout, table[:, block], previous=np.array([3.0 + 4 * math.pi]))
    np.testing.assert_allclose(table[:, block.start], np.array([3.0, 2 * math.pi - 3.0, 2 * math.pi - 2.9])
                               + 4 * math.pi)
    layout, block = blocks["float"]
    table[1, block.start + 3:block.stop] *= -1  # the same rotation, the other hemisphere
    joint_channels.make_continuous(layout, table[:, block])
    quats = table[:, block.start + 3:block.stop]
    assert np.all(np.einsum("ij,ij->i", quats[1:], quats[:-1]) >= 0)
