"""World displays with RViz semantics, planned onto replay frames (pure: numpy only).

:func:`plan_displays` takes each display topic's decoded messages (:class:`DisplayMessages`) and returns one
:class:`DisplayTrack` per topic, dispatching on the message type through :data:`DISPLAY_PLANNERS`:

=========  =====================================================================  ======================
kind       message types                                                          geometry
=========  =====================================================================  ======================
points     ``sensor_msgs/PointCloud2``, ``sensor_msgs/LaserScan``,                :class:`PointSet`
           ``sensor_msgs/MultiEchoLaserScan``
lines      ``nav_msgs/Path``, ``geometry_msgs/PolygonStamped``                    :class:`PolylineSet`
arrows     ``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped``,          :class:`ArrowSet`
           ``PoseArray``, ``nav_msgs/Odometry``
map        ``nav_msgs/OccupancyGrid``                                             :class:`.MapGeometry`
camera     ``sensor_msgs/CameraInfo``                                             :class:`.CameraGeometry`
=========  =====================================================================  ======================

and two more: ``camera_image`` (``sensor_msgs/Image``, ``CompressedImage``, shown in the frustum of their CameraInfo
topic: :class:`.CameraImageGeometry`) and ``trajectory`` (``moveit_msgs/DisplayTrajectory``,
``trajectory_msgs/JointTrajectory``, drawn with the robot model: :class:`.TrajectoryGeometry`).

Each kind's module ends with a ``PLANNERS`` table (message type -> :data:`PlanDisplay`); a new kind (maps, camera
images, planned trajectories) adds its module's table to :data:`DISPLAY_PLANNERS` below. Shared conventions (TF at
the header stamp, frame spans, decay, options) are in :mod:`.model`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays import arrows, camera, lines, maps, points, trajectories
from apollo_blender_core.planning.displays.arrows import ARROWS_KIND, ArrowSet
from apollo_blender_core.planning.displays.lines import LINES_KIND, PolylineSet
from apollo_blender_core.planning.displays.model import (
    SHOWN_FOREVER,
    DisplayContext,
    DisplayCounts,
    DisplayMessages,
    DisplayOptions,
    DisplayTrack,
    PlanDisplay,
    count_read,
)
from apollo_blender_core.planning.displays.points import POINTS_KIND, ColorScale, PointSet
from apollo_blender_core.planning.markers.model import TransformLookup

DISPLAY_PLANNERS: dict[str, PlanDisplay] = {
    **points.PLANNERS,
    **lines.PLANNERS,
    **arrows.PLANNERS,
    **maps.PLANNERS,
    **camera.PLANNERS,
    **trajectories.PLANNERS,
}
"""Message type -> planner. Kinds in other modules register by adding their ``PLANNERS`` table here."""

__all__ = [
    "ARROWS_KIND", "DISPLAY_PLANNERS", "LINES_KIND", "POINTS_KIND", "SHOWN_FOREVER", "ArrowSet", "ColorScale",
    "DisplayContext", "DisplayCounts", "DisplayMessages", "DisplayOptions", "DisplayTrack", "PlanDisplay", "PointSet",
    "PolylineSet", "plan_displays",
]


def plan_displays(
    messages: Sequence[DisplayMessages],
    frame_stamps_ns: ArrayLike,
    frame_numbers: ArrayLike,
    fixed_frame: str,
    lookup_many: TransformLookup | None = None,
    header_to_log_ns: int = 0,
    options: DisplayOptions | None = None,
    robot: Any = None,
) -> list[DisplayTrack]:
    """Plan every display topic onto the replay frames; one track per topic, in the order given.

    Args:
        messages: each topic's decoded messages.
        frame_stamps_ns: (F,) log time each replay frame shows, ascending (``ReplayPlan`` has them).
        frame_numbers: (F,) Blender frame number of each of those frames.
        fixed_frame: the world frame everything is drawn in.
        lookup_many: TF lookups ``(target, source, stamps_ns) -> (T, 4, 4)``, NaN rows (or None) where unknown;
            None without TF (then only messages in the fixed frame are shown).
        header_to_log_ns: add to header stamps to get log time (``Session.header_to_log_ns``).
        options: looks and decimation (:class:`DisplayOptions`); defaults to ``DisplayOptions()``.
        robot: the robot model (``Robot``) planned trajectories are drawn with.

    Raises:
        ReplayError: a message type without a display, or frame arrays of different lengths or out of order.
    """
    stamps = np.asarray(frame_stamps_ns, dtype=np.int64).reshape(-1)
    numbers = np.asarray(frame_numbers, dtype=np.int64).reshape(-1)
    if stamps.shape != numbers.shape:
        raise ReplayError(f"displays: {stamps.size} frame stamps but {numbers.size} frame numbers (expected one "
                          "number per stamp)")
    if np.any(np.diff(stamps) < 0) or np.any(np.diff(numbers) <= 0):
        raise ReplayError("displays: frame stamps must not decrease and frame numbers must increase")
    context = DisplayContext(stamps, numbers, fixed_frame, lookup_many, int(header_to_log_ns),
                             options or DisplayOptions(), {m.topic: m for m in messages}, robot)
    tracks = []
    for topic in messages:
        planner = DISPLAY_PLANNERS.get(topic.msgtype)
        if planner is None:
            raise ReplayError(f"display topic {topic.topic}: no display for message type {topic.msgtype!r}; "
                              f"displayed types: {sorted(DISPLAY_PLANNERS)}")
        track = planner(topic, context)
        count_read(track.counts, topic)
        tracks.append(track)
    return tracks
