"""apollo_blender_core: the pure part of apollo_blender (Python + numpy; never imports bpy, mathutils or rclpy).

Robot models from URDF/xacro/URDD, kinematics, URDDs, session files and rosbags, and the planning of replays.
The Blender layer lives in :mod:`apollo_blender_core.blender`, the only subpackage that imports bpy.

The names below the errors are imported on first use (:mod:`apollo_blender_core.lazy_exports`), so that
``import apollo_blender_core`` stays fast; type checkers see them through the ``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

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

if TYPE_CHECKING:
    from apollo_blender_core.model.ik import IKResult
    from apollo_blender_core.model.mesh_files import load_mesh
    from apollo_blender_core.model.meshes import MeshData
    from apollo_blender_core.model.robot import Robot
    from apollo_blender_core.planning.figure.model import FigureOptions, FigurePlan
    from apollo_blender_core.planning.figure.plan import plan_figure
    from apollo_blender_core.planning.inputs import SessionLike
    from apollo_blender_core.planning.markers import MarkerTimeline, build_marker_timeline
    from apollo_blender_core.planning.replay_plan import ReplayOptions, ReplayPlan, plan_replay
    from apollo_blender_core.session import Session, SessionWriter, read_session
    from apollo_blender_core.urdd import ResourcesRootDirectory, build_urdd, robot_from_urdd
    from apollo_blender_core.urdd.robots import load_robot

# public name -> module that defines it (the TYPE_CHECKING imports above, as the interpreter runs them)
_LAZY = {
    "IKResult": "apollo_blender_core.model.ik",
    "load_mesh": "apollo_blender_core.model.mesh_files",
    "MeshData": "apollo_blender_core.model.meshes",
    "Robot": "apollo_blender_core.model.robot",
    "FigureOptions": "apollo_blender_core.planning.figure.model",
    "FigurePlan": "apollo_blender_core.planning.figure.model",
    "plan_figure": "apollo_blender_core.planning.figure.plan",
    "MarkerTimeline": "apollo_blender_core.planning.markers",
    "build_marker_timeline": "apollo_blender_core.planning.markers",
    "SessionLike": "apollo_blender_core.planning.inputs",
    "ReplayOptions": "apollo_blender_core.planning.replay_plan",
    "ReplayPlan": "apollo_blender_core.planning.replay_plan",
    "plan_replay": "apollo_blender_core.planning.replay_plan",
    "Session": "apollo_blender_core.session",
    "SessionWriter": "apollo_blender_core.session",
    "read_session": "apollo_blender_core.session",
    "ResourcesRootDirectory": "apollo_blender_core.urdd",
    "build_urdd": "apollo_blender_core.urdd",
    "robot_from_urdd": "apollo_blender_core.urdd",
    "load_robot": "apollo_blender_core.urdd.robots",
}

__all__ = [
    "ApolloBlenderError",
    "FigureOptions",
    "FigurePlan",
    "IKResult",
    "KinematicsError",
    "MarkerTimeline",
    "MeshData",
    "MeshError",
    "RenderError",
    "ReplayError",
    "ReplayOptions",
    "ReplayPlan",
    "ResourcesRootDirectory",
    "Robot",
    "Session",
    "SessionError",
    "SessionLike",
    "SessionWriter",
    "URDDError",
    "URDFError",
    "build_marker_timeline",
    "build_urdd",
    "load_mesh",
    "load_robot",
    "plan_figure",
    "plan_replay",
    "read_session",
    "robot_from_urdd",
]

if not TYPE_CHECKING:
    from apollo_blender_core.lazy_exports import lazy_getattr

    __getattr__, __dir__ = lazy_getattr(__name__, _LAZY)
