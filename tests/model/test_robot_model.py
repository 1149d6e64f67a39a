"""The Robot API: tree queries, DoF layout (floating, planar, mimic), joint values and motions, JointState input."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from apollo_blender_core.errors import KinematicsError, URDFError
from apollo_blender_core.model.elements import Joint, Link, Mimic
from apollo_blender_core.model.loading import load_urdf_robot
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.model.transforms import make_transform, rpy_to_matrix

MIXED = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="world"/>
  <link name="base"/>
  <link name="slider"/>
  <link name="arm"/>
  <link name="finger_a"/>
  <link name="finger_b"/>
  <link name="finger_c"/>
  <joint name="float" type="floating"><parent link="world"/><child link="base"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.1 -0.2 0.3"/></joint>
  <joint name="plane" type="planar"><parent link="base"/><child link="slider"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/></joint>
  <joint name="elbow" type="revolute"><parent link="slider"/><child link="arm"/>
    <origin xyz="0.4 0 0" rpy="0 0.3 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2.5" effort="1" velocity="3"/>
  </joint>
  <joint name="fa" type="prismatic"><parent link="arm"/><child link="finger_a"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
  <joint name="fb" type="prismatic"><parent link="arm"/><child link="finger_b"/><axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/><mimic joint="fa" multiplier="2" offset="0.01"/></joint>
  <joint name="fc" type="prismatic"><parent link="arm"/><child link="finger_c"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="fb" multiplier="-3" offset="0.5"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def mixed() -> Robot:
    return load_urdf_robot(MIXED)


def test_dof_layout_of_floating_planar_and_mimic_joints(mixed: Robot) -> None:
    assert mixed.dof_names == (
        "float/x", "float/y", "float/z", "float/roll", "float/pitch", "float/yaw",
        "plane/x", "plane/y", "plane/yaw", "elbow", "fa",
    )
    assert mixed.num_dofs == 11
    assert mixed.joint("float").dof_indices == (0, 1, 2, 3, 4, 5)
    assert mixed.joint("plane").dof_indices == (6, 7, 8)
    assert mixed.joint("fb").dof_indices == () and mixed.joint("fb").mimic == Mimic("fa", 2.0, 0.01)
    np.testing.assert_array_equal(mixed.lower[:9], -np.inf)
    np.testing.assert_allclose(mixed.lower[9:], [-2, 0])
    np.testing.assert_allclose(mixed.upper[9:], [2.5, 0.04])
    assert mixed.joint("elbow").velocity == 3.0


def test_tree_queries(mixed: Robot) -> None:
    assert mixed.root_link == "world"
    assert mixed.parent_joint("world") is None
    parent = mixed.parent_joint("arm")
    assert parent is not None and parent.name == "elbow"
    assert [j.name for j in mixed.child_joints("arm")] == ["fa", "fb", "fc"]
    assert mixed.link_index("finger_c") == 6
    with pytest.raises(KinematicsError, match=r"no link 'nope'; links: world, base"):
        mixed.link_index("nope")


def test_mimic_of_mimic_joint_values(mixed: Robot) -> None:
    q = np.zeros(mixed.num_dofs)
    q[mixed.dof_index("fa")] = 0.02
    q[mixed.dof_index("elbow")] = 0.7
    values = mixed.joint_values(q)
    by_name = dict(zip(mixed.joint_names, values, strict=True))
    assert by_name["elbow"] == pytest.approx(0.7)
    assert by_name["fb"] == pytest.approx(2 * 0.02 + 0.01)
    assert by_name["fc"] == pytest.approx(-3 * (2 * 0.02 + 0.01) + 0.5)
    assert by_name["float"] == 0.0 and by_name["plane"] == 0.0


def test_joint_motion_composes_to_fk(mixed: Robot) -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, size=(5, mixed.num_dofs))
    poses = mixed.fk(q)
    motion = mixed.joint_motion(q)
    assert motion.shape == (5, len(mixed.joints), 4, 4)
    for j, joint in enumerate(mixed.joints):
        T_parent_child = joint.origin @ motion[:, j]
        expected = poses[:, mixed.link_index(joint.parent)] @ T_parent_child
        np.testing.assert_allclose(poses[:, mixed.link_index(joint.child)], expected, atol=1e-12)


def test_floating_and_planar_motion_follow_the_documented_convention(mixed: Robot) -> None:
    q = np.zeros(mixed.num_dofs)
    q[0:6] = [0.5, -0.25, 1.0, 0.3, -0.4, 1.2]
    q[6:9] = [0.2, -0.7, 0.9]
    motion = mixed.joint_motion(q)
    expected_float = make_transform(rpy_to_matrix([0.3, -0.4, 1.2]), [0.5, -0.25, 1.0])
    np.testing.assert_allclose(motion[mixed.joint_index("float")], expected_float, atol=1e-15)
    # planar with axis z: x along x, y along y, yaw about z
    expected_plane = make_transform(rpy_to_matrix([0, 0, 0.9]), [0.2, -0.7, 0.0])
    np.testing.assert_allclose(motion[mixed.joint_index("plane")], expected_plane, atol=1e-15)


def test_planar_joint_about_a_tilted_axis_stays_in_its_plane() -> None:
    robot = load_urdf_robot("""<robot name="p"><link name="a"/><link name="b"/>
      <joint name="pl" type="planar"><parent link="a"/><child link="b"/><axis xyz="1 1 0"/></joint></robot>""")
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    np.testing.assert_allclose(robot.joint("pl").axis, axis)
    poses = robot.fk(np.random.default_rng(0).uniform(-2, 2, size=(20, 3)))
    np.testing.assert_allclose(poses[:, 1, :3, 3] @ axis, 0.0, atol=1e-12)
    np.testing.assert_allclose(poses[:, 1, :3, :3] @ axis, np.broadcast_to(axis, (20, 3)), atol=1e-12)


def test_q_from_joint_positions(mixed: Robot, caplog: pytest.LogCaptureFixture) -> None:
    names = ["fa", "ghost", "elbow", "fb", "plane/yaw"]
    with caplog.at_level(logging.WARNING, logger="apollo_blender_core.model.robot"):
        q = mixed.q_from_joint_positions(names, [0.03, 9.0, -0.5, 123.0, 0.25])
        mixed.q_from_joint_positions(names, [0.03, 9.0, -0.5, 123.0, 0.25])
    assert q[mixed.dof_index("fa")] == 0.03 and q[mixed.dof_index("elbow")] == -0.5
    assert q[mixed.dof_index("plane/yaw")] == 0.25
    assert q[mixed.dof_index("float/x")] == 0.0
    assert 123.0 not in q and 9.0 not in q  # mimic positions follow their leader; unknown names are ignored
    reports = [r for r in caplog.records if "ghost" in r.getMessage()]
    assert len(reports) == 1
    _, unknown = mixed.match_joint_names(names)
    assert unknown == ["ghost"]
    batch = mixed.q_from_joint_positions(["elbow"], [[0.1], [0.2], [0.3]], default=7.0)
    assert batch.shape == (3, mixed.num_dofs)
    np.testing.assert_allclose(batch[:, mixed.dof_index("elbow")], [0.1, 0.2, 0.3])
    assert batch[0, mixed.dof_index("fa")] == 7.0
    with pytest.raises(KinematicsError, match="3 joint names"):
        mixed.q_from_joint_positions(["a", "b", "c"], [1.0, 2.0])


def test_default_q_is_clipped_into_the_limits() -> None:
    robot = load_urdf_robot("""<robot name="r"><link name="a"/><link name="b"/>
      <joint name="j" type="prismatic"><parent link="a"/><child link="b"/>
      <limit lower="0.1" upper="0.2" effort="1" velocity="1"/></joint></robot>""")
    assert robot.q_from_joint_positions([], np.zeros(0))[0] == pytest.approx(0.1)


def test_fk_rejects_a_wrong_shape(mixed: Robot) -> None:
    with pytest.raises(KinematicsError, match=r"q has shape \(3,\), expected \(\.\.\., 11\) for robot 'mixed'"):
        mixed.fk(np.zeros(3))


def test_elements_are_frozen_and_arrays_read_only(mixed: Robot) -> None:
    joint = mixed.joint("elbow")
    with pytest.raises(AttributeError):
        joint.name = "x"  # type: ignore[misc]
    with pytest.raises(ValueError):
        joint.origin[0, 0] = 2.0
    assert isinstance(mixed.links[0], Link) and isinstance(joint, Joint)


def test_robot_can_be_built_from_elements() -> None:
    origin = make_transform(t=[0, 0, 1])
    links = [Link("a"), Link("b")]
    joints = [Joint("j", "continuous", "a", "b", origin, np.array([0.0, 0.0, 1.0]), dof_indices=(0,))]
    robot = Robot("built", links, joints)
    assert robot.dof_names == ("j",) and robot.root_link == "a"
    np.testing.assert_allclose(robot.fk([0.0])[1], origin)


def test_mimic_robots_from_shared_data() -> None:
    robot = load_urdf_robot(shared_data("urdf", "robotiq_2f_85", "robotiq_2f_85_gripper_visualization", "urdf",
                                   "robotiq_arg2f_85_model.urdf"))
    assert robot.dof_names == ("finger_joint",)
    values = dict(zip(robot.joint_names, robot.joint_values([0.4]), strict=True))
    multipliers = {j.name: j.mimic.multiplier for j in robot.joints if j.mimic is not None}
    assert sorted(multipliers.values()) == [-1, -1, 1, 1, 1]  # as written in the URDF
    for name, multiplier in multipliers.items():
        assert values[name] == pytest.approx(0.4 * multiplier)


def test_panda_mimic_without_attributes_defaults_to_one_and_zero(tmp_path: Path) -> None:
    robot = load_urdf_robot(shared_data("urdf", "panda", "moveit_resources_panda_description", "urdf", "panda.urdf"))
    mimic = robot.joint("panda_finger_joint2").mimic
    assert mimic == Mimic("panda_finger_joint1", 1.0, 0.0)


def test_large_batches_match_single_configurations_with_floating_planar_and_mimic(mixed: Robot) -> None:
    q = np.random.default_rng(9).uniform(-2, 2, size=(300, mixed.num_dofs))  # beyond the small-batch path
    batched = mixed.fk(q)
    one_by_one = np.stack([mixed.fk(row) for row in q[::37]])
    np.testing.assert_allclose(batched[::37], one_by_one, atol=1e-13)
    motion = mixed.joint_motion(q)
    for j, joint in enumerate(mixed.joints):
        np.testing.assert_allclose(batched[:, mixed.link_index(joint.child)],
                                   batched[:, mixed.link_index(joint.parent)] @ joint.origin @ motion[:, j], atol=1e-12)


def test_robots_without_degrees_of_freedom() -> None:
    single = load_urdf_robot('<robot name="one"><link name="a"/></robot>')
    assert single.num_dofs == 0 and single.fk(np.zeros(0)).shape == (1, 4, 4)
    assert single.fk(np.zeros((40, 0))).shape == (40, 1, 4, 4)
    fixed = load_urdf_robot('<robot name="two"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
                       '<parent link="a"/><child link="b"/><origin xyz="1 0 0"/></joint></robot>')
    np.testing.assert_allclose(fixed.fk([])[1, :3, 3], [1, 0, 0])
    assert fixed.joint_values(np.zeros((2, 0))).shape == (2, 1)
    assert not fixed.ik("b", np.eye(4)).success


def test_robot_from_elements_checks_dof_indices() -> None:
    links = [Link("a"), Link("b")]
    joint = Joint("j", "revolute", "a", "b", np.eye(4), np.array([0.0, 0.0, 1.0]), dof_indices=(3,))
    with pytest.raises(URDFError, match=r"dof_indices \[3\] are not 0\.\.0 in joint order"):
        Robot("bad", links, [joint])


def test_robot_from_elements_checks_link_names() -> None:
    joint = Joint("j", "fixed", "a", "ghost", np.eye(4), np.array([1.0, 0.0, 0.0]))
    with pytest.raises(URDFError, match=r"joint 'j' names child link 'ghost', which is not among its links"):
        Robot("bad", [Link("a")], [joint])
