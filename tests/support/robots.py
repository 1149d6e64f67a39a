"""Small robots as URDF text, for the tests that need a robot but no particular one."""

from __future__ import annotations

#: One joint of every moving type and a fixed one, with axes off the coordinate axes and a rotated origin:
#: floating ``float`` (6 DoFs), planar ``plane`` (3), continuous ``spin``, prismatic ``lift``, fixed ``tool``; 11 DoFs.
#: ``body`` has a red box visual, ``slider`` a sphere, ``wheel`` a cylinder; ``lift`` and ``tool`` have no visuals.
JOINT_ZOO_URDF = """<robot name="every_joint">
  <link name="world"/>
  <link name="body"><visual><geometry><box size="0.4 0.2 0.1"/></geometry>
    <material name="red"><color rgba="1 0 0 1"/></material></visual></link>
  <link name="slider"><visual><geometry><sphere radius="0.05"/></geometry></visual></link>
  <link name="wheel"><visual><geometry><cylinder radius="0.1" length="0.05"/></geometry></visual></link>
  <link name="lift"/><link name="tool"/>
  <joint name="float" type="floating"><parent link="world"/><child link="body"/>
    <origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/></joint>
  <joint name="plane" type="planar"><parent link="body"/><child link="slider"/><axis xyz="0 1 1"/>
    <origin xyz="0 0.3 0"/></joint>
  <joint name="spin" type="continuous"><parent link="slider"/><child link="wheel"/><axis xyz="1 0 0"/>
    <origin xyz="0 0 0.5" rpy="0 1.0 0"/></joint>
  <joint name="lift" type="prismatic"><parent link="wheel"/><child link="lift"/><axis xyz="0 0 -1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="tool" type="fixed"><parent link="lift"/><child link="tool"/><origin xyz="0 0 0.1"/></joint>
</robot>"""

#: A three-joint arm (revolute ``shoulder`` about z, revolute ``elbow`` about y on a rolled origin, continuous
#: ``wrist`` about x) on the root link ``base``, a visual on every link.
ARM_URDF = """<robot name="arm">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="upper"><visual><geometry><cylinder radius="0.04" length="0.4"/></geometry></visual></link>
  <link name="fore"><visual><geometry><box size="0.3 0.05 0.05"/></geometry></visual></link>
  <link name="hand"><visual><geometry><sphere radius="0.05"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <origin xyz="0 0 0.3"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><axis xyz="0 1 0"/>
    <origin xyz="0 0 0.4" rpy="0.2 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="wrist" type="continuous"><parent link="fore"/><child link="hand"/><axis xyz="1 0 0"/>
    <origin xyz="0.3 0 0"/></joint>
</robot>"""
