"""Session files (the boundary between the ROS side and the Blender side) and reading any rosbag.

``SessionWriter`` writes a session (rosbag2-style MCAP with the robot's meshes attached); ``read_session`` reads
a session or any ROS 1 / ROS 2 bag into a :class:`Session` of numpy arrays. Spec: docs/session-format.md.
"""

from __future__ import annotations

import importlib
from typing import Any

from apollo_blender_core.session.format import SESSION_FORMAT, SESSION_VERSION
from apollo_blender_core.session.writer import SessionWriter

# public name -> module that defines it (imported on first use: reading pulls in rosbags' typestores)
_LAZY = {
    "read_session": "apollo_blender_core.session.reader",
    "Session": "apollo_blender_core.session.reader",
    "JointTrajectory": "apollo_blender_core.session.decode.jointstate",
    "Marker": "apollo_blender_core.session.decode.markers",
    "MarkerEvent": "apollo_blender_core.session.decode.markers",
    "TFBuffer": "apollo_blender_core.session.decode.tf",
    "DisplayMessages": "apollo_blender_core.session.displays",
    "DisplayReading": "apollo_blender_core.session.displays",
    "repair_session": "apollo_blender_core.session.repair",
}

__all__ = ["SESSION_FORMAT", "SESSION_VERSION", "SessionWriter", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'apollo_blender_core.session' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
