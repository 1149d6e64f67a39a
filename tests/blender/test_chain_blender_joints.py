"""ChainBlender on a synthetic robot with every joint type: floating (location + quaternion, hemisphere
continuity), planar, continuous, prismatic, fixed; and the base pose of the instance."""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.robots import JOINT_ZOO_URDF  # noqa: E402

from apollo_blender_core.blender import compat  # noqa: E402
from apollo_blender_core.blender.animation import fcurve_keys  # noqa: E402
from apollo_blender_core.blender.robot_objects import ChainBlender  # noqa: E402
from apollo_blender_core.errors import KinematicsError, ReplayError  # noqa: E402
from apollo_blender_core.model.transforms import rpy_to_matrix  # noqa: E402
from apollo_blender_core.urdd.robots import load_robot  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _pose_error(blender_robot: ChainBlender, T_expected: np.ndarray, T_base: np.ndarray | None = None) -> float:
    base = np.eye(4) if T_base is None else T_base
    return max(float(np.abs(np.array(obj.matrix_world) - base @ T_expected[i]).max())
               for i, obj in enumerate(blender_robot.link_objects))


def test_every_joint_type_follows_fk() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    blender_robot = ChainBlender.spawn(robot)
    rng = np.random.default_rng(5)
    states = rng.uniform(-1.2, 1.2, size=(4, robot.num_dofs))
    frames = [1, 4, 10, 11]  # non-uniform
    blender_robot.keyframe_trajectory(frames, states)
    scene = bpy.context.scene
    for frame, q in zip(frames, states, strict=True):
        scene.frame_set(frame)
        assert _pose_error(blender_robot, robot.fk(q)) < 1e-5, frame
    assert blender_robot.motion_object("float").rotation_mode == "QUATERNION"
    assert compat.find_fcurve(blender_robot.motion_object("float"), "rotation_quaternion", 0) is not None
    for joint in ("plane", "spin", "lift"):  # one F-curve per DoF on the motion empty
        n_curves = len(list(compat.iter_fcurves(blender_robot.motion_object(joint))))
        assert n_curves == len(robot.joint(joint).dof_indices), joint


def test_midpoints_of_one_dof_joints_are_joint_space_midpoints() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    blender_robot = ChainBlender.spawn(robot)
    q0, q1 = np.zeros(robot.num_dofs), np.zeros(robot.num_dofs)
    for name, a, b in (("plane/x", 0.1, 0.5), ("plane/yaw", -1.0, 1.0), ("spin", 0.2, 2.0), ("lift", 0.3, -0.4)):
        q0[robot.dof_index(name)], q1[robot.dof_index(name)] = a, b
    blender_robot.keyframe_trajectory([1, 3], [q0, q1])
    bpy.context.scene.frame_set(2)
    assert _pose_error(blender_robot, robot.fk(0.5 * (q0 + q1))) < 1e-5


def test_floating_quaternions_stay_in_one_hemisphere() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    blender_robot = ChainBlender.spawn(robot)
    yaw = robot.dof_index("float/yaw")
    states = np.zeros((5, robot.num_dofs))
    states[:, yaw] = np.linspace(0, 2.2 * math.pi, 5)  # turns past 2 pi: w changes sign without continuity
    blender_robot.keyframe_discrete_trajectory(states, frame_stride=2)
    motion = blender_robot.motion_object("float")
    keys = np.array([[k.co[1] for k in compat.find_fcurve(motion, "rotation_quaternion", i).keyframe_points]
                     for i in range(4)]).T
    assert np.all(np.einsum("ij,ij->i", keys[1:], keys[:-1]) > 0)
    bpy.context.scene.frame_set(2)  # halfway through the first 0.55 pi turn
    q_mid = np.zeros(robot.num_dofs)
    q_mid[yaw] = 0.5 * 0.55 * math.pi
    assert _pose_error(blender_robot, robot.fk(q_mid)) < 1e-5


def test_base_pose_keys_location_and_continuous_quaternion() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    blender_robot = ChainBlender.spawn(robot)
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, :3] = rpy_to_matrix(np.array([[0, 0, 0.0], [0, 0, 3.0], [0, 0, -3.0]]))  # -3 rad ~ 3.28 rad
    T[:, :3, 3] = [[0, 0, 0], [1, 0, 0], [2, 1, 0]]
    blender_robot.keyframe_base_poses([1, 11, 21], T)
    q = np.zeros(robot.num_dofs)
    scene = bpy.context.scene
    for frame, T_base in zip((1, 11, 21), T, strict=True):
        scene.frame_set(frame)
        assert _pose_error(blender_robot, robot.fk(q), T_base) < 1e-5
    scene.frame_set(16)  # short way from 3.0 to 3.28 rad: yaw 3.14 at the midpoint
    R_mid = rpy_to_matrix(np.array([0, 0, 0.5 * (3.0 + 2 * math.pi - 3.0)]))
    np.testing.assert_allclose(np.array(blender_robot.root_object.matrix_world)[:3, :3], R_mid, atol=1e-5)
    blender_robot.set_base_pose(np.eye(4), frame=30)
    with pytest.raises(ReplayError, match=r"expected finite \(4, 4\)"):
        blender_robot.set_base_pose(np.eye(3))


def test_default_look_uses_urdf_colours() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    blender_robot = ChainBlender.spawn(robot)
    body = blender_robot.mesh_objects("plain", "body")
    assert len(body) == 1
    assert body[0].color[0] > 0.9 and body[0].color[1] < 0.1 and body[0].color[2] < 0.1
    assert blender_robot.mesh_objects("plain", "lift") == []


def test_spawn_into_a_collection_at_a_base_pose_from_urdf_text() -> None:
    parent = bpy.data.collections.new("robots")
    bpy.context.scene.collection.children.link(parent)
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(np.array([0.0, 0.0, 0.5]))
    T[:3, 3] = [1.0, 2.0, 0.0]
    blender_robot = ChainBlender.spawn(JOINT_ZOO_URDF, collection=parent, base_pose=T, name="probe")
    assert blender_robot.collection.name in parent.children
    assert blender_robot.root_object.name in blender_robot.collection.objects
    bpy.context.view_layer.update()
    robot = blender_robot.robot
    assert _pose_error(blender_robot, robot.fk(blender_robot.state), T) < 1e-5


def _all_keys(blender_robot: ChainBlender) -> dict[str, np.ndarray]:
    return {f"{fcurve.data_path}[{fcurve.array_index}] of {joint}": np.stack(fcurve_keys(fcurve))
            for joint in ("float", "plane", "spin", "lift")
            for fcurve in compat.iter_fcurves(blender_robot.motion_object(joint))}


def test_a_trajectory_as_a_list_of_lists_keys_what_the_array_keys() -> None:
    robot = load_robot(JOINT_ZOO_URDF)
    states = np.random.default_rng(5).uniform(-0.8, 0.8, size=(30, robot.num_dofs))
    from_array = ChainBlender.spawn(robot, name="array")
    from_array.keyframe_discrete_trajectory(states, frame_stride=2)
    from_list = ChainBlender.spawn(robot, name="list")
    from_list.keyframe_discrete_trajectory(states.tolist(), frame_stride=2)
    array_keys, list_keys = _all_keys(from_array), _all_keys(from_list)
    assert array_keys.keys() == list_keys.keys() and len(array_keys) >= 4
    for name, keys in array_keys.items():
        assert keys.shape == (2, 30), name
        np.testing.assert_array_equal(list_keys[name], keys, err_msg=name)


@pytest.mark.parametrize("states", [[[0.1] * 3, [0.2] * 2], [["a", "b"]], [[0.1, [0.2]]]],
                         ids=["ragged", "strings", "nested"])
def test_a_trajectory_list_that_is_not_rows_of_numbers_is_reported(states: list) -> None:
    blender_robot = ChainBlender.spawn(JOINT_ZOO_URDF)
    with pytest.raises(KinematicsError, match="states of robot 'every_joint'"):
        blender_robot.keyframe_discrete_trajectory(states)
