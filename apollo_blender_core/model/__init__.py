"""The robot model (pure): rotations and transforms, URDF/xacro parsing, the ``Robot``, kinematics and meshes.

The lowest layer: nothing here knows URDDs, sessions, plans or Blender.
"""
