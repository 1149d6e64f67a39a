"""The demo: its robot (a UR5e from the airo-models wheel), its publisher node and the ``apollo-blender demo``
command, which records the publisher over loopback ROS 2 and replays the session."""
