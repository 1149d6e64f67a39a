"""apollo_blender_core: the pure part of apollo_blender (Python + numpy; never imports bpy, mathutils or rclpy).

Robot models from URDF/xacro/URDD, kinematics, URDDs, session files and rosbags, and the planning of replays.
The Blender layer lives in :mod:`apollo_blender_core.blender`, the only subpackage that imports bpy.

Names are imported lazily so that ``import apollo_blender_core`` stays fast.
"""

from __future__ import annotations

import importlib
from typing import Any

from apollo_blender_core.errors import (
    ApolloBlenderError,
    KinematicsError,
    MeshError,
    RenderError,
    ReplayError,
    SessionError,
    URDDError,
    URDFError,
)

# public name -> module that defines it
_LAZY = {
    "load_robot": "apollo_blender_core.urdd.robots",
    "Robot": "apollo_blender_core.model.robot",
    "IKResult": "apollo_blender_core.model.ik",
    "build_urdd": "apollo_blender_core.urdd",
    "ResourcesRootDirectory": "apollo_blender_core.urdd",
    "robot_from_urdd": "apollo_blender_core.urdd",
    "load_mesh": "apollo_blender_core.model.mesh_files",
    "MeshData": "apollo_blender_core.model.meshes",
    "read_session": "apollo_blender_core.session",
    "Session": "apollo_blender_core.session",
    "SessionWriter": "apollo_blender_core.session",
    "plan_replay": "apollo_blender_core.planning.replay",
    "ReplayOptions": "apollo_blender_core.planning.replay",
    "ReplayPlan": "apollo_blender_core.planning.replay",
    "build_marker_timeline": "apollo_blender_core.planning.markers",
    "MarkerTimeline": "apollo_blender_core.planning.markers",
}

__all__ = [
    "ApolloBlenderError",
    "KinematicsError",
    "MeshError",
    "RenderError",
    "ReplayError",
    "SessionError",
    "URDDError",
    "URDFError",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'apollo_blender_core' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
