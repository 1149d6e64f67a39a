"""The demo robot (airo-models UR5e) and its trajectory: pure code, no ROS, no Blender."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest
from lxml import etree

from apollo_blender_core.errors import URDFError
from apollo_blender_ros.demo import demo_robot

TINY_URDF = """<robot name="tiny">
  <link name="a"><visual><geometry><mesh filename="meshes/a.stl" scale="1 1 1"/></geometry></visual></link>
  <link name="b"><visual><geometry><mesh filename='package://pkg/b.stl'/></geometry></visual></link>
  <link name="c"><visual><geometry><mesh filename="/abs/c.stl"/></geometry></visual></link>
</robot>"""


def test_relative_mesh_paths_become_absolute_file_uris(tmp_path: Path) -> None:
    text = demo_robot.absolute_mesh_uris(TINY_URDF, tmp_path)
    uris = re.findall(r"filename=[\"']([^\"']+)", text)
    assert uris == [(tmp_path / "meshes" / "a.stl").as_uri(), "package://pkg/b.stl", "/abs/c.stl"]
    assert 'scale="1 1 1"' in text


def test_trajectory_starts_at_rest_and_is_smooth() -> None:
    t = np.linspace(0.0, 12.0, 1201)
    q = demo_robot.demo_joint_positions(t)
    assert q.shape == (1201, len(demo_robot.DEMO_JOINT_NAMES))
    velocity = np.gradient(q, t, axis=0)
    np.testing.assert_allclose(velocity[0], 0.0, atol=0.05)
    assert np.abs(velocity).max() < 3.0  # rad/s: well inside a UR5e's joint speed limits
    assert np.abs(np.diff(velocity, axis=0)).max() < 0.1  # no jumps in velocity between 10 ms samples
    assert np.ptp(q, axis=0).min() > 0.3  # every joint really moves
    np.testing.assert_allclose(demo_robot.demo_joint_positions(3.0)[0], q[300])


def test_trajectory_rejects_a_matrix_of_times() -> None:
    with pytest.raises(ValueError, match=r"t_s must be a scalar or a \(T,\) array"):
        demo_robot.demo_joint_positions(np.zeros((2, 2)))


def test_unknown_demo_robot_names_the_choices() -> None:
    with pytest.raises(URDFError, match=r"unknown demo robot 'r2d2'; choose one of \['ur3e', 'ur5e'\]"):
        demo_robot.find_demo_urdf("r2d2")


def test_demo_description_is_self_contained_xml() -> None:
    pytest.importorskip("airo_models", reason="needs the demo robot package airo-models")
    text = demo_robot.demo_robot_description()
    root = etree.fromstring(text.encode())  # namespace-aware: the drake: prefix must be declared
    assert root.get("name") == "ur5e"
    uris = [mesh.get("filename") for mesh in root.iter("mesh")]
    assert len(uris) == 13  # 7 visuals + 6 collisions
    for uri in uris:
        assert uri.startswith("file://"), uri
        assert Path(unquote(urlparse(uri).path)).is_file(), uri
    joints = {j.get("name") for j in root.iter("joint") if j.get("type") == "revolute"}
    assert joints == set(demo_robot.DEMO_JOINT_NAMES)


def test_tool_path_stays_in_front_of_the_robot_above_the_table() -> None:
    pytest.importorskip("airo_models", reason="needs the demo robot package airo-models")
    robot_module = pytest.importorskip("apollo_blender_core.urdd.robots", reason="needs the robot model")
    robot = robot_module.load_robot(demo_robot.demo_robot_description())
    q = demo_robot.demo_state_vector(robot, np.linspace(0.0, 10.0, 101))
    tool = demo_robot.end_effector_positions(robot, q)
    assert tool.shape == (101, 3)
    assert tool[:, 2].min() > 0.15 and tool[:, 2].max() < 1.0
    shoulder = np.array([0.0, 0.0, 0.1625])
    assert np.linalg.norm(tool - shoulder, axis=1).max() < 0.95  # inside the UR5e's reach (850 mm + wrist)
    assert np.ptp(tool, axis=0).min() > 0.2  # a real 3-D loop, not a point
    target = demo_robot.demo_target_position(robot)
    assert np.min(np.linalg.norm(tool - target, axis=1)) < 0.02  # the cube sits on the path
