"""Live planning (pure: numpy, no rclpy or bpy): what a live view shows now, from the raw messages of each step.

:mod:`.mirror` turns one step's raw messages into a :class:`~.mirror.LiveFrame` (joints, robot base, markers and
displays), :mod:`.markers` keeps the current markers and :mod:`.display_mirror` the current world displays, each planned
with replay's planners. The ROS side (:mod:`apollo_blender_ros.live`) only subscribes and steps; the Blender side
(:mod:`apollo_blender_core.blender.live`) applies a frame.
"""
