"""Live: Blender as a view of a running robot (docs/live.md), the ROS side.

:mod:`.engine` subscribes and steps (rclpy) and :mod:`.command` is ``apollo-blender live`` (imports rclpy only
when run); the bounded publisher for the tests and the benchmark is :mod:`apollo_blender_ros.testing.live_traffic`.
What a step's messages show is planned by the pure :mod:`apollo_blender_core.live`; the Blender side that applies a
frame is :mod:`apollo_blender_core.blender.live`.
"""

#: How far DDS discovery reaches (``ROS_AUTOMATIC_DISCOVERY_RANGE``).
DISCOVERY_RANGES = ("localhost", "subnet", "system_default", "off")
