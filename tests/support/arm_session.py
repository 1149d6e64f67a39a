"""A tiny recorded arm for the figure tests: a session (SessionWriter, CDR from rosbags) with a three-link arm on a
fixed base and its joint states.

The arm stands on ``base_link``: ``shoulder`` turns about z, ``elbow`` about y, and ``tool`` is a fixed leaf at the
end (the figure's default trail). Over :data:`SECONDS` the shoulder sweeps 0 -> 1.5 rad and the elbow 0.2 -> 1.0
rad, at 50 Hz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from apollo_blender_core.session import SessionWriter
from support.ros_messages import S, T, cdr, joint_state

T0 = 1_700_000_000 * S
SECONDS = 2.0
RATE_HZ = 50
JOINTS = ("shoulder", "elbow")
ARM_URDF = """<robot name="arm">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <link name="base_link"><visual><geometry><box size="0.3 0.3 0.1"/></geometry><material name="grey"/></visual>
    </link>
  <link name="upper"><visual><origin xyz="0 0 0.25"/><geometry><box size="0.06 0.06 0.5"/></geometry>
    <material name="blue"/></visual></link>
  <link name="fore"><visual><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry>
    <material name="blue"/></visual></link>
  <link name="tool"><visual><geometry><sphere radius="0.04"/></geometry><material name="grey"/></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0 0 0.5"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tip" type="fixed"><parent link="fore"/><child link="tool"/><origin xyz="0.4 0 0"/></joint>
</robot>"""


def arm_positions(t_s: float) -> list[float]:
    """The joint positions at ``t_s`` seconds from the start."""
    u = min(max(t_s / SECONDS, 0.0), 1.0)
    return [1.5 * u, 0.2 + 0.8 * u]


def write_arm_session(path: Path) -> Path:
    """Write the session (see the module docstring) to ``path``; returns it."""
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, cdr(T["std_msgs/msg/String"](data=ARM_URDF), "std_msgs/msg/String"), T0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for step in np.arange(int(SECONDS * RATE_HZ) + 1):
            ns = T0 + int(step) * S // RATE_HZ
            writer.write(js, joint_state(ns, list(JOINTS), arm_positions((ns - T0) / S)), ns)
    return path
