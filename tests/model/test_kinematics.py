"""FK against pinocchio, Jacobians against finite differences, IK on UR5 and Panda, and the transforms."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from apollo_blender_core.errors import KinematicsError
from apollo_blender_core.model.loading import load_urdf_robot
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.model.transforms import (
    axis_angle_to_matrix,
    invert_transform,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    matrix_to_rpy,
    quaternion_to_matrix,
    rotation_error,
    rpy_to_matrix,
    transform_from_xyz_quaternion,
    transform_points,
    transform_to_xyz_quaternion,
)

ROBOT_FILES = {
    "ur5": ("ur_description", "ur5.urdf"),
    "fanuc": ("moveit_resources_fanuc_description", "fanuc.urdf"),
    "panda": ("moveit_resources_panda_description", "panda.urdf"),
    "robotiq_2f_85": ("robotiq_2f_85_gripper_visualization", "robotiq_arg2f_85_model.urdf"),
    "robotiq_2f_140": ("robotiq_2f_140_gripper_visualization", "robotiq_arg2f_140_model.urdf"),
    "turtlebot3_burger": ("turtlebot3_description", "turtlebot3_burger.urdf"),
    "pr2": ("moveit_resources_pr2_description", "robot.xml"),
}
_CACHE: dict[str, Robot] = {}


def shared_robot(name: str) -> Robot:
    if name not in _CACHE:
        folder, file = ROBOT_FILES[name]
        _CACHE[name] = load_urdf_robot(shared_data("urdf", name, folder, "urdf", file))
    return _CACHE[name]


def random_q(robot: Robot, rng: np.random.Generator, count: int) -> np.ndarray:
    low = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    high = np.where(np.isfinite(robot.upper), robot.upper, math.pi)
    return rng.uniform(low, high, size=(count, robot.num_dofs))


def pinocchio_poses(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Link poses from pinocchio, fed with our joint values (pinocchio 2.7 has no mimic joints of its own)."""
    pin = pytest.importorskip("pinocchio", reason="pinocchio (pin wheel) is the independent FK reference")
    model = pin.buildModelFromXML(robot.urdf_xml)
    data = model.createData()
    frame_ids = [model.getFrameId(name, pin.BODY) for name in robot.link_names]
    assert all(fid < model.nframes for fid in frame_ids)
    values = robot.joint_values(q)
    out = np.empty((len(q), len(robot.link_names), 4, 4))
    for i in range(len(q)):
        q_pin = pin.neutral(model)
        for j, joint in enumerate(robot.joints):
            if joint.type == "fixed":
                continue
            joint_model = model.joints[model.getJointId(joint.name)]
            if joint_model.nq == 1:
                q_pin[joint_model.idx_q] = values[i, j]
            else:  # continuous joints are (cos, sin) in pinocchio
                q_pin[joint_model.idx_q:joint_model.idx_q + 2] = [math.cos(values[i, j]), math.sin(values[i, j])]
        pin.forwardKinematics(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(frame_ids):
            out[i, k] = data.oMf[fid].homogeneous
    return out


@pytest.mark.parametrize("name", sorted(ROBOT_FILES))
def test_fk_matches_pinocchio_at_100_random_configurations(name: str) -> None:
    robot = shared_robot(name)
    q = random_q(robot, np.random.default_rng(42), 100)
    expected = pinocchio_poses(robot, q)
    np.testing.assert_allclose(robot.fk(q), expected, atol=1e-9, rtol=0)


def naive_poses(robot: Robot, q: np.ndarray) -> np.ndarray:
    """A deliberately plain reference: recursion from the root, one joint and one configuration at a time."""
    values = robot.joint_values(q)
    poses = {robot.root_link: np.eye(4)}

    def visit(link: str) -> None:
        for joint in robot.child_joints(link):
            value = values[robot.joint_index(joint.name)]
            motion = np.eye(4)
            if joint.type in ("revolute", "continuous"):
                motion[:3, :3] = axis_angle_to_matrix(joint.axis * value)
            elif joint.type == "prismatic":
                motion[:3, 3] = joint.axis * value
            poses[joint.child] = poses[link] @ joint.origin @ motion
            visit(joint.child)

    visit(robot.root_link)
    return np.stack([poses[name] for name in robot.link_names])


@pytest.mark.parametrize("name", sorted(ROBOT_FILES))
def test_fk_matches_a_plain_recursive_reference(name: str) -> None:
    # Runs without pinocchio too (the core-only environment).
    robot = shared_robot(name)
    q = random_q(robot, np.random.default_rng(8), 20)
    expected = np.stack([naive_poses(robot, row) for row in q])
    np.testing.assert_allclose(robot.fk(q), expected, atol=1e-12, rtol=0)


def test_mimic_joints_move_in_the_pinocchio_comparison() -> None:
    # Guard against a vacuous comparison: the PR2 gripper's mimic links must actually move with their leader.
    robot = shared_robot("pr2")
    q = robot.zero_configuration()
    moved = q.copy()
    moved[robot.dof_index("r_gripper_l_finger_joint")] = 0.4
    child = robot.link_index(robot.joint("r_gripper_r_finger_joint").child)
    assert robot.joint("r_gripper_r_finger_joint").mimic is not None
    assert not np.allclose(robot.fk(q)[child], robot.fk(moved)[child])
    np.testing.assert_allclose(robot.fk(moved[None]), pinocchio_poses(robot, moved[None]), atol=1e-9, rtol=0)


def test_root_is_identity_and_batch_shapes_are_kept() -> None:
    robot = shared_robot("pr2")
    rng = np.random.default_rng(0)
    q = random_q(robot, rng, 2500).reshape(50, 50, robot.num_dofs)  # crosses the internal block size
    poses = robot.fk(q)
    assert poses.shape == (50, 50, len(robot.links), 4, 4)
    assert np.all(poses[..., robot.link_index(robot.root_link), :, :] == np.eye(4))
    single = np.stack([robot.fk(q[7, i]) for i in range(50)])
    np.testing.assert_allclose(poses[7], single, atol=1e-14)
    assert robot.joint_values(q).shape == (50, 50, len(robot.joints))
    assert robot.joint_motion(q[0]).shape == (50, len(robot.joints), 4, 4)


def numeric_jacobian(robot: Robot, q: np.ndarray, link: str, eps: float = 1e-6) -> np.ndarray:
    index = robot.link_index(link)
    jac = np.zeros((6, robot.num_dofs))
    for k in range(robot.num_dofs):
        plus, minus = q.copy(), q.copy()
        plus[k] += eps
        minus[k] -= eps
        T_plus, T_minus = robot.fk(plus)[index], robot.fk(minus)[index]
        jac[:3, k] = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * eps)
        jac[3:, k] = rotation_error(T_plus[:3, :3], T_minus[:3, :3]) / (2 * eps)
    return jac


MIXED = """<robot name="mixed"><link name="w"/><link name="b"/><link name="s"/><link name="a"/><link name="f"/>
<link name="g"/>
<joint name="fl" type="floating"><parent link="w"/><child link="b"/><origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/>
</joint>
<joint name="pl" type="planar"><parent link="b"/><child link="s"/><origin xyz="0 0 0.2" rpy="0.4 0 0"/>
<axis xyz="0 0.6 0.8"/></joint>
<joint name="el" type="revolute"><parent link="s"/><child link="a"/><origin xyz="0.3 0 0.1"/><axis xyz="1 0 0"/>
<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
<joint name="pr" type="prismatic"><parent link="a"/><child link="f"/><origin xyz="0 0.2 0"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="mm" type="revolute"><parent link="f"/><child link="g"/><origin xyz="0.1 0.1 0.1"/><axis xyz="0 1 0"/>
<limit lower="-3" upper="3" effort="1" velocity="1"/><mimic joint="el" multiplier="-1.5" offset="0.2"/></joint>
</robot>"""


@pytest.mark.parametrize(
    ("name", "link"),
    [("ur5", "tool0"), ("panda", "panda_hand"), ("pr2", "r_gripper_r_finger_tip_link"),
     ("robotiq_2f_85", "left_inner_finger")],
)
def test_jacobian_matches_finite_differences(name: str, link: str) -> None:
    robot = shared_robot(name)
    rng = np.random.default_rng(7)
    for q in random_q(robot, rng, 5):
        np.testing.assert_allclose(robot.jacobian(q, link), numeric_jacobian(robot, q, link), atol=1e-6)


def test_jacobian_of_floating_planar_and_mimic_joints() -> None:
    robot = load_urdf_robot(MIXED)
    rng = np.random.default_rng(11)
    q = rng.uniform(-1.2, 1.2, size=(6, robot.num_dofs))
    jac = robot.jacobian(q, "g")
    assert jac.shape == (6, 6, robot.num_dofs)
    for i in range(len(q)):
        np.testing.assert_allclose(jac[i], numeric_jacobian(robot, q[i], "g"), atol=1e-6)
    np.testing.assert_array_equal(robot.jacobian(q[0], "w"), 0.0)
    many = rng.uniform(-1.2, 1.2, size=(40, robot.num_dofs))  # the batched FK path under the Jacobian
    np.testing.assert_allclose(robot.jacobian(many, "g")[::13], np.stack([robot.jacobian(x, "g") for x in many[::13]]),
                               atol=1e-12)


def test_jacobian_rejects_an_unknown_link() -> None:
    robot = load_urdf_robot(MIXED)
    with pytest.raises(KinematicsError, match="no link 'hand'"):
        robot.jacobian(np.zeros(robot.num_dofs), "hand")


@pytest.mark.parametrize(("name", "link"), [("ur5", "tool0"), ("panda", "panda_hand")])
def test_ik_reaches_fk_targets_in_at_least_99_percent_of_200_trials(name: str, link: str) -> None:
    robot = shared_robot(name)
    rng = np.random.default_rng(2024)
    targets = robot.fk(random_q(robot, rng, 200))[:, robot.link_index(link)]
    successes = 0
    for trial, T_target in enumerate(targets):
        result = robot.ik(link, T_target, seed=trial)
        assert np.all(result.q >= robot.lower) and np.all(result.q <= robot.upper)
        if result.success:
            successes += 1
            reached = robot.fk(result.q)[robot.link_index(link)]
            assert np.linalg.norm(reached[:3, 3] - T_target[:3, 3]) <= 1e-6
            assert np.linalg.norm(rotation_error(T_target[:3, :3], reached[:3, :3])) <= 1e-6
            assert result.position_error <= 1e-6 and result.rotation_error <= 1e-6
    assert successes >= 198


def test_ik_position_only() -> None:
    robot = shared_robot("panda")
    target = np.eye(4)
    target[:3, 3] = [0.4, 0.2, 0.5]
    result = robot.ik("panda_hand", target, position_only=True)
    assert result.success and result.rotation_error == 0.0
    np.testing.assert_allclose(robot.fk(result.q)[robot.link_index("panda_hand"), :3, 3], [0.4, 0.2, 0.5], atol=1e-6)


def test_ik_miss_is_a_result_not_an_exception() -> None:
    robot = shared_robot("ur5")
    target = np.eye(4)
    target[:3, 3] = [5.0, 0.0, 0.0]  # far beyond the UR5's ~0.85 m reach
    result = robot.ik("tool0", target, restarts=3, max_iterations=50)
    assert not result.success
    assert result.position_error > 3.0
    assert result.iterations > 0
    assert np.all(result.q >= robot.lower) and np.all(result.q <= robot.upper)
    with pytest.raises(KinematicsError, match="T_target must be a finite"):
        robot.ik("tool0", np.zeros((3, 3)))


def test_ik_respects_joint_limits(tmp_path: Path) -> None:
    robot = load_urdf_robot("""<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
      <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
      <joint name="t" type="fixed"><parent link="b"/><child link="c"/><origin xyz="1 0 0"/></joint></robot>""")
    reachable = robot.fk([0.3])[2]
    assert robot.ik("c", reachable).success
    unreachable = robot.fk([0.0])[2].copy()
    unreachable[:3, :3] = rpy_to_matrix([0, 0, 1.0])
    unreachable[:3, 3] = [math.cos(1.0), math.sin(1.0), 0.0]
    result = robot.ik("c", unreachable, restarts=2)
    assert not result.success
    assert result.q[0] == pytest.approx(0.5)


# -- transforms ---------------------------------------------------------------------------------------------------


def test_rotation_conversions_round_trip() -> None:
    rng = np.random.default_rng(5)
    rpy = rng.uniform([-math.pi, -math.pi / 2 + 1e-3, -math.pi], [math.pi, math.pi / 2 - 1e-3, math.pi], (200, 3))
    R = rpy_to_matrix(rpy)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(matrix_to_rpy(R), rpy, atol=1e-9)
    quat = matrix_to_quaternion(R)
    assert np.all(quat[:, 3] >= 0)
    np.testing.assert_allclose(quaternion_to_matrix(quat), R, atol=1e-12)
    rotvec = matrix_to_axis_angle(R)
    np.testing.assert_allclose(axis_angle_to_matrix(rotvec), R, atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix([0.0, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(quaternion_to_matrix([0, 0, math.sin(0.5), math.cos(0.5)]), rpy_to_matrix([0, 0, 1.0]),
                               atol=1e-15)
    with pytest.raises(ValueError, match="zero-length"):
        quaternion_to_matrix([0, 0, 0, 0])
    from apollo_blender_core.model.transforms import unit_quaternion_to_matrix

    np.testing.assert_allclose(unit_quaternion_to_matrix(quat), R, atol=1e-12)
    assert np.isnan(unit_quaternion_to_matrix([np.nan, 0, 0, 1])).any()  # no check: NaN passes through


def test_transform_helpers() -> None:
    T = transform_from_xyz_quaternion([1, 2, 3], matrix_to_quaternion(rpy_to_matrix([0.3, 0.2, 0.1])))
    np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-15)
    xyz, quat = transform_to_xyz_quaternion(T)
    np.testing.assert_allclose(xyz, [1, 2, 3])
    np.testing.assert_allclose(transform_from_xyz_quaternion(xyz, quat), T, atol=1e-15)
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(transform_points(T, points), (T[:3, :3] @ points.T).T + np.array([1, 2, 3]))
    np.testing.assert_allclose(matrix_to_rpy(rpy_to_matrix([0.4, math.pi / 2, 0.1]))[1], math.pi / 2)


def test_fk_writes_into_a_given_array() -> None:
    robot = shared_robot("ur5")
    q = random_q(robot, np.random.default_rng(1), 40).reshape(4, 10, 6)
    out = np.empty((4, 10, len(robot.links), 4, 4))
    assert robot.fk(q, out=out) is out
    np.testing.assert_allclose(out, robot.fk(q), atol=0)
    with pytest.raises(KinematicsError, match=r"out must be a C-contiguous float64 array of shape \(4, 10, 11, 4, 4\)"):
        robot.fk(q, out=np.empty((4, 10, 11, 4, 4), dtype=np.float32))
