"""Record a session: ``ros2 launch apollo_blender record.launch.py output:=run.mcap``.

Every argument is a parameter of the recorder node (docs/recorder.md); lists are comma separated, e.g.
``joint_states_topics:=/joint_states,/gripper/joint_states`` or ``package_paths:=my_robot=/src/my_robot``.
Values reach the node as strings and the node converts them, so ``max_duration_s:=60`` and ``record_tf:=false``
work as written.
"""

from __future__ import annotations

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

# (name, default, description); the names are the node's parameters.
ARGUMENTS = [
    ("output", "", "session file to write ('' = apollo_session_<timestamp>.mcap in the current folder)"),
    ("robot_description_topic", "/robot_description", "latched URDF topic ('' to skip)"),
    ("joint_states_topics", "/joint_states", "sensor_msgs/JointState topics, comma separated ('*' = all)"),
    ("marker_topics", "*", "visualization_msgs/Marker topics, comma separated ('*' = all, '' = none)"),
    ("marker_array_topics", "*", "visualization_msgs/MarkerArray topics, comma separated ('*' = all, '' = none)"),
    ("record_tf", "true", "record /tf and /tf_static"),
    ("display_topics", "*", "map, path, pose, odometry, scan, camera info and planned trajectory topics, comma "
     "separated ('*' = all, '' = none)"),
    ("heavy_topics", "", "point cloud and image topics, comma separated ('*' = all, '' = none)"),
    ("extra_topics", "", "more topics of any type, comma separated"),
    ("package_paths", "", "pkg=/dir entries, comma separated, searched before the ament index for meshes"),
    ("max_duration_s", "0.0", "stop this many seconds after the first message received (0 = until Ctrl-C)"),
    ("flush_period_s", "1.0", "longest time a message stays in memory before it is on disk"),
    ("embed_meshes", "true", "embed the robot's mesh and texture files in the session"),
    ("status_period_s", "5.0", "seconds between status lines (0 = none)"),
    ("queue_mb", "512.0", "most megabytes waiting for the disk before new messages are dropped (and counted)"),
]


def generate_launch_description() -> LaunchDescription:
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, default, text in ARGUMENTS]
    recorder = Node(
        package="apollo_blender",
        executable="recorder",
        name="apollo_blender_recorder",
        output="screen",
        emulate_tty=True,
        parameters=[{name: ParameterValue(LaunchConfiguration(name), value_type=str) for name, _, _ in ARGUMENTS}],
    )
    return LaunchDescription([*declared, recorder])
