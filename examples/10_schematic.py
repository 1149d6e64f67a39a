"""Paper figure: a schematic of a mobile manipulator (base, arm, gripper) drawn with pooled primitives."""

import numpy as np
from example_support import finish

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
frame = 1
grey, dark, accent = (0.55, 0.58, 0.62), (0.15, 0.15, 0.18), (0.95, 0.55, 0.1)

# mobile base: a box on four wheels
cubes = BlenderCubeSet(4)
cubes.set_cube_at_frame([0.0, 0.0, 0.16], [0, 0, 0], [0.7, 0.5, 0.18], frame, color=grey)
wheels = BlenderCylinderSet(4)
for x in (-0.22, 0.22):
    for y in (-0.27, 0.27):
        wheels.set_cylinder_at_frame([x, y, 0.08], [np.pi / 2, 0, 0], 0.08, 0.05, frame, color=dark)

# arm: links as lines, joints as spheres
joints = np.array([[0.15, 0.0, 0.25], [0.15, 0.0, 0.45], [0.45, 0.0, 0.75], [0.75, 0.0, 0.6]])
links = BlenderLineSet(3)
spheres = BlenderSphereSet(4)
for k in range(len(joints) - 1):
    links.set_line_at_frame(joints[k], joints[k + 1], frame, radius=0.035, color=grey)
for p in joints:
    spheres.set_sphere_at_frame(p, frame, radius=0.055, color=accent)

# parallel gripper: a palm and two fingers
tip = joints[-1] + np.array([0.0, 0.0, -0.06])
cubes.set_cube_at_frame(tip, [0, 0, 0], [0.04, 0.16, 0.04], frame, color=dark)
for y in (-0.065, 0.065):
    cubes.set_cube_at_frame(tip + np.array([0.0, y, -0.07]), [0, 0, 0], [0.03, 0.02, 0.12], frame, color=dark)

# frames of the base and the tool
triads = BlenderTriadSet(2)
T_base = np.eye(4)
T_base[:3, 3] = [-0.2, -0.12, 0.25]  # on the top of the base
triads.set_triad_at_frame(T_base, frame, size=0.2)
T_tool = np.eye(4)
T_tool[:3, :3] = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]
T_tool[:3, 3] = tip + np.array([0.0, 0.0, -0.15])
triads.set_triad_at_frame(T_tool, frame, size=0.12)

finish(__file__, frame=frame, azimuth_deg=-60.0, elevation_deg=22.0)
