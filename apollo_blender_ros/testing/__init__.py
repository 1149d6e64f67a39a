"""Bounded ROS 2 publishers and the messages they send, for the tests and the benchmarks (no command uses them).

:mod:`.synthetic_traffic` is the recorder's synthetic load, :mod:`.live_traffic` a robot for the live view and
:mod:`.synthetic_displays` the display messages both send, each field a function of the message's index. Run them
in an isolated ROS environment (:func:`apollo_blender_ros.isolation.isolate_ros_network`).
"""
