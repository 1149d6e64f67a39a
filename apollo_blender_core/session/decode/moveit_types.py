"""Message definitions of the MoveIt types a session may carry (``moveit_msgs/msg/DisplayTrajectory``,
``DisplayRobotState`` and what they hold), for rosbags stores that lack them: rosbags ships no moveit_msgs.

The display decoders read these messages without rosbags; a store needs the definitions only to convert or
deserialise them (ROS 1 bags, tests that build messages). The fields are those of moveit_msgs on ROS 2 Humble and
later (constants left out: they take no bytes).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

MOVEIT_DEFINITIONS = {
    "object_recognition_msgs/msg/ObjectType": """
string key
string db
""",
    "moveit_msgs/msg/CollisionObject": """
std_msgs/Header header
geometry_msgs/Pose pose
string id
object_recognition_msgs/ObjectType type
shape_msgs/SolidPrimitive[] primitives
geometry_msgs/Pose[] primitive_poses
shape_msgs/Mesh[] meshes
geometry_msgs/Pose[] mesh_poses
shape_msgs/Plane[] planes
geometry_msgs/Pose[] plane_poses
string[] subframe_names
geometry_msgs/Pose[] subframe_poses
byte operation
""",
    "moveit_msgs/msg/AttachedCollisionObject": """
string link_name
moveit_msgs/CollisionObject object
string[] touch_links
trajectory_msgs/JointTrajectory detach_posture
float64 weight
""",
    "moveit_msgs/msg/RobotState": """
sensor_msgs/JointState joint_state
sensor_msgs/MultiDOFJointState multi_dof_joint_state
moveit_msgs/AttachedCollisionObject[] attached_collision_objects
bool is_diff
""",
    "moveit_msgs/msg/RobotTrajectory": """
trajectory_msgs/JointTrajectory joint_trajectory
trajectory_msgs/MultiDOFJointTrajectory multi_dof_joint_trajectory
""",
    "moveit_msgs/msg/DisplayTrajectory": """
string model_id
moveit_msgs/RobotTrajectory[] trajectory
moveit_msgs/RobotState trajectory_start
""",
    "moveit_msgs/msg/ObjectColor": """
string id
std_msgs/ColorRGBA color
""",
    "moveit_msgs/msg/DisplayRobotState": """
moveit_msgs/RobotState state
moveit_msgs/ObjectColor[] highlight_links
bool hide
""",
}


@lru_cache(maxsize=1)
def moveit_types() -> dict[str, Any]:
    """rosbags parse trees of :data:`MOVEIT_DEFINITIONS`, for ``Typestore.register`` or ``build_typestore``'s
    ``extra`` (on top of a store with the standard ROS 2 messages)."""
    from rosbags.typesys import get_types_from_msg

    types: dict[str, Any] = {}
    for name, text in MOVEIT_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    return types
