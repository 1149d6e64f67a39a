"""ChainBlender on real robots: after keyframing, every link object sits at robot.fk(q) (and at fk of the midpoint
state on a subframe midpoint), mimic joints follow their leaders, continuous joints take the short way."""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from conftest import shared_data  # noqa: E402

from apollo_blender_core.blender import compat  # noqa: E402
from apollo_blender_core.blender.robot_objects import LINK_PROPERTY, ROBOT_PROPERTY, ChainBlender  # noqa: E402
from apollo_blender_core.errors import KinematicsError, ReplayError  # noqa: E402
from apollo_blender_core.urdd.robots import load_robot  # noqa: E402

ROBOTS = {
    "ur5": ("ur5", "ur_description", "urdf", "ur5.urdf"),
    "panda": ("panda", "moveit_resources_panda_description", "urdf", "panda.urdf"),
    "robotiq_2f_85": ("robotiq_2f_85", "robotiq_2f_85_gripper_visualization", "urdf", "robotiq_arg2f_85_model.urdf"),
    "turtlebot3": ("turtlebot3_burger", "turtlebot3_description", "urdf", "turtlebot3_burger.urdf"),
    "pr2": ("pr2", "moveit_resources_pr2_description", "urdf", "robot.xml"),
}
_loaded: dict[str, object] = {}


def robot_named(key: str) -> object:
    if key not in _loaded:
        _loaded[key] = load_robot(shared_data("urdf", *ROBOTS[key]))
    return _loaded[key]


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def random_states(robot: object, n: int, seed: int = 0) -> np.ndarray:
    """Random states within limits; unlimited (continuous) joints within +-1.5 rad, so that consecutive states
    differ by less than pi and unwrapping leaves them alone."""
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(robot.lower), robot.lower, -1.5)
    upper = np.where(np.isfinite(robot.upper), robot.upper, 1.5)
    return rng.uniform(lower, upper, size=(n, robot.num_dofs))


def max_pose_error(blender_robot: ChainBlender, T_expected: np.ndarray) -> float:
    return max(float(np.abs(np.array(obj.matrix_world) - T_expected[i]).max())
               for i, obj in enumerate(blender_robot.link_objects))


@pytest.mark.parametrize("key", ["ur5", "panda", "robotiq_2f_85", "turtlebot3"])
def test_keyframed_links_follow_fk_on_frames_and_midpoints(key: str) -> None:
    robot = robot_named(key)
    blender_robot = ChainBlender.spawn(robot)
    states = random_states(robot, 6, seed=len(key))
    frames = blender_robot.keyframe_discrete_trajectory(states, frame_stride=4, start_frame=1)
    np.testing.assert_allclose(frames, [1, 5, 9, 13, 17, 21])
    scene = bpy.context.scene
    for k, frame in enumerate(frames):
        scene.frame_set(int(frame))
        assert max_pose_error(blender_robot, robot.fk(states[k])) < 1e-5, (key, frame)
    for k in range(len(frames) - 1):
        scene.frame_set(int(frames[k]) + 2)  # exact midpoint between two keys
        midpoint = 0.5 * (states[k] + states[k + 1])
        assert max_pose_error(blender_robot, robot.fk(midpoint)) < 1e-5, (key, "midpoint", k)
    scene.frame_set(int(frames[0]), subframe=0.5)  # a subframe: 1/8 of the way
    assert max_pose_error(blender_robot, robot.fk(states[0] + (states[1] - states[0]) / 8)) < 1e-5


def test_pr2_keyframes_follow_fk() -> None:
    robot = robot_named("pr2")
    blender_robot = ChainBlender.spawn(robot)
    assert len(blender_robot.link_objects) == 95
    states = random_states(robot, 2, seed=7)
    blender_robot.keyframe_trajectory([10, 20], states)
    scene = bpy.context.scene
    for frame, q in ((10, states[0]), (20, states[1]), (15, 0.5 * (states[0] + states[1]))):
        scene.frame_set(frame)
        assert max_pose_error(blender_robot, robot.fk(q)) < 1e-5, frame


def test_mimic_joints_are_baked_without_drivers() -> None:
    robot = robot_named("robotiq_2f_85")
    multipliers = sorted({j.mimic.multiplier for j in robot.joints if j.mimic is not None})
    assert multipliers == [-1.0, 1.0]
    blender_robot = ChainBlender.spawn(robot)
    blender_robot.keyframe_trajectory([1, 11], [[0.0], [0.7]])
    for obj in blender_robot.collection.objects:
        assert obj.animation_data is None or len(obj.animation_data.drivers) == 0
    scene = bpy.context.scene
    scene.frame_set(6)
    values = robot.joint_values(np.array([0.35]))
    for joint in robot.joints:
        if joint.mimic is not None:
            motion = blender_robot.motion_object(joint.name)
            assert motion.rotation_euler[2] == pytest.approx(values[robot.joint_index(joint.name)], abs=1e-6)
            assert compat.find_fcurve(motion, "rotation_euler", 2) is not None


def test_continuous_wheels_unwrap_along_time() -> None:
    robot = robot_named("turtlebot3")
    blender_robot = ChainBlender.spawn(robot)
    wheel = next(j for j in robot.joints if j.type == "continuous")
    dof = robot.dof_index(wheel.name)
    states = np.zeros((3, robot.num_dofs))
    states[:, dof] = [3.0, -3.0, -2.5]  # wrapped angles of a wheel turning forward through +-pi
    blender_robot.keyframe_discrete_trajectory(states, frame_stride=10, start_frame=1)
    fcurve = compat.find_fcurve(blender_robot.motion_object(wheel.name), "rotation_euler", 2)
    keyed = [k.co[1] for k in fcurve.keyframe_points]
    np.testing.assert_allclose(keyed, [3.0, 2 * math.pi - 3.0, 2 * math.pi - 2.5], atol=1e-5)
    # a later single key continues next to the last one instead of spinning back
    blender_robot.keyframe_state(31, np.where(np.arange(robot.num_dofs) == dof, -3.0, 0.0))
    assert fcurve.keyframe_points[-1].co[1] == pytest.approx(2 * math.pi - 3.0, abs=1e-5)
    scene = bpy.context.scene
    scene.frame_set(16)  # halfway between -3 and -2.5 the short way, not through zero
    T = np.array(blender_robot.link_object(wheel.child).matrix_world)
    q_mid = np.zeros(robot.num_dofs)
    q_mid[dof] = -2.75
    np.testing.assert_allclose(T, robot.fk(q_mid)[robot.link_index(wheel.child)], atol=1e-5)


def test_set_state_and_keyframe_state_and_replacing_keys() -> None:
    robot = robot_named("ur5")
    blender_robot = ChainBlender.spawn(robot)
    q1, q2 = np.full(robot.num_dofs, 1.0), np.full(robot.num_dofs, -0.5)
    blender_robot.set_state(q1)
    bpy.context.view_layer.update()
    assert max_pose_error(blender_robot, robot.fk(q1)) < 1e-5
    blender_robot.keyframe_state(1)
    blender_robot.set_state(q2)
    blender_robot.keyframe_state(50)
    np.testing.assert_allclose(blender_robot.state, q2)
    blender_robot.keyframe_trajectory([50], [q1])  # rewriting a key replaces it
    motion = blender_robot.motion_object(robot.joints[next(i for i, j in enumerate(robot.joints)
                                                           if j.type == "revolute")].name)
    assert len(compat.find_fcurve(motion, "rotation_euler", 2).keyframe_points) == 2
    bpy.context.scene.frame_set(50)
    assert max_pose_error(blender_robot, robot.fk(q1)) < 1e-5


def test_link_objects_carry_names_and_custom_properties() -> None:
    robot = robot_named("ur5")
    blender_robot = ChainBlender.spawn(robot, name="arm")
    assert blender_robot.collection.name == "arm"
    for i, link in enumerate(robot.link_names):
        obj = blender_robot.link_object(link)
        assert obj is blender_robot.link_object(i) or obj == blender_robot.link_object(i)
        assert obj[ROBOT_PROPERTY] == "arm" and obj[LINK_PROPERTY] == link
    found = {o[LINK_PROPERTY] for o in bpy.data.objects if o.get(ROBOT_PROPERTY) == "arm" and o.type == "EMPTY"
             and LINK_PROPERTY in o}
    assert found == set(robot.link_names)
    assert ChainBlender.spawn(robot, name="arm").name == "arm.001"


def test_bad_input_is_reported() -> None:
    robot = robot_named("ur5")
    blender_robot = ChainBlender.spawn(robot)
    with pytest.raises(KinematicsError, match=r"num_dofs = 6"):
        blender_robot.set_state([0.0, 1.0])
    with pytest.raises(KinematicsError, match="no link 'hand'"):
        blender_robot.link_object("hand")
    with pytest.raises(KinematicsError, match="link index 99"):
        blender_robot.link_object(99)
    with pytest.raises(ReplayError, match="frames must strictly increase"):
        blender_robot.keyframe_trajectory([2, 1], np.zeros((2, 6)))
    with pytest.raises(ReplayError, match=r"3 frames need states of shape \(3, 6\)"):
        blender_robot.keyframe_trajectory([1, 2, 3], np.zeros((2, 6)))
    with pytest.raises(ReplayError, match="needs a URDD Chain, a Robot or a URDF path"):
        ChainBlender.spawn(42)


def test_a_saved_blend_keeps_the_animation_and_the_link_properties(tmp_path: object) -> None:
    robot = robot_named("ur5")
    blender_robot = ChainBlender.spawn(robot, name="saved")
    states = random_states(robot, 2, seed=11)
    blender_robot.keyframe_trajectory([1, 9], states)
    blender_robot.set_all_links_plain_mesh_alpha(0.5, frame=1)
    path = str(tmp_path / "robot.blend")  # type: ignore[operator]
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    links = {o[LINK_PROPERTY]: o for o in bpy.data.objects
             if o.get(ROBOT_PROPERTY) == "saved" and o.type == "EMPTY" and LINK_PROPERTY in o}
    assert set(links) == set(robot.link_names)
    bpy.context.scene.frame_set(5)
    expected = robot.fk(0.5 * (states[0] + states[1]))
    for i, name in enumerate(robot.link_names):
        np.testing.assert_allclose(np.array(links[name].matrix_world), expected[i], atol=1e-5)
    meshes = [o for o in bpy.data.objects if o.get(ROBOT_PROPERTY) == "saved" and o.type == "MESH"]
    assert meshes and all(o.color[3] == pytest.approx(0.5) for o in meshes)
