"""Session files (the boundary between the ROS side and the Blender side) and reading any rosbag.

``SessionWriter`` writes a session (rosbag2-style MCAP with the robot's meshes attached); ``read_session`` reads
a session or any ROS 1 / ROS 2 bag into a :class:`Session` of numpy arrays. Spec: docs/session-format.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from apollo_blender_core.session.format import SESSION_FORMAT, SESSION_VERSION
from apollo_blender_core.session.writer import SessionWriter

if TYPE_CHECKING:
    from apollo_blender_core.session.decode.jointstate import JointTrajectory
    from apollo_blender_core.session.decode.marker_events import Marker, MarkerEvent
    from apollo_blender_core.session.decode.tf import TFBuffer
    from apollo_blender_core.session.display_reading import DisplayMessages, DisplayReading
    from apollo_blender_core.session.reader import Session, read_session
    from apollo_blender_core.session.repair import repair_session

# public name -> module that defines it (imported on first use: reading pulls in rosbags' typestores)
_LAZY = {
    "JointTrajectory": "apollo_blender_core.session.decode.jointstate",
    "Marker": "apollo_blender_core.session.decode.marker_events",
    "MarkerEvent": "apollo_blender_core.session.decode.marker_events",
    "TFBuffer": "apollo_blender_core.session.decode.tf",
    "DisplayMessages": "apollo_blender_core.session.display_reading",
    "DisplayReading": "apollo_blender_core.session.display_reading",
    "Session": "apollo_blender_core.session.reader",
    "read_session": "apollo_blender_core.session.reader",
    "repair_session": "apollo_blender_core.session.repair",
}

__all__ = [
    "SESSION_FORMAT",
    "SESSION_VERSION",
    "DisplayMessages",
    "DisplayReading",
    "JointTrajectory",
    "Marker",
    "MarkerEvent",
    "Session",
    "SessionWriter",
    "TFBuffer",
    "read_session",
    "repair_session",
]

if not TYPE_CHECKING:
    from apollo_blender_core.lazy_exports import lazy_getattr

    __getattr__, __dir__ = lazy_getattr(__name__, _LAZY)
