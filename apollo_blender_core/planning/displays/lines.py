"""Line displays (pure): ``nav_msgs/Path`` (an open polyline through the poses' positions) and
``geometry_msgs/PolygonStamped`` (a closed polyline through the corners) into one :class:`PolylineSet` per topic.

As in RViz, a Path's poses are drawn in the Path's header frame (each pose's own frame id is ignored), posed with TF
at the Path's header stamp, and each message replaces the previous one (or decays after ``decay_s``). An empty
message replaces the previous one with nothing. Lines are ``line_width_m`` wide, coloured ``flat_color`` (by
default RViz's (25, 255, 0), darkened to stand out on a light background: ``DisplayOptions.flat_rgba``) with
``alpha``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.planning.displays.model import (
    DisplayContext,
    DisplayCounts,
    DisplayMessages,
    DisplayTrack,
    report_unresolved,
)
from apollo_blender_core.session.decode.poses import PATH_TYPE, POLYGON_STAMPED_TYPE

LINES_KIND = "lines"
PATH_GREEN = (25 / 255, 1.0, 0.0)


@dataclass(frozen=True)
class PolylineSet:
    """The kept polylines of one topic, in log-time order.

    Attributes:
        points: (N, 3) float32 metres in the fixed frame, polyline after polyline.
        counts: (M,) int64 points of each polyline.
        closed: whether each polyline ends with an edge back to its first point (polygons).
        colors: (M, 4) float32 linear RGBA of each polyline.
        start_frame, end_frame: (M,) int32 Blender frames each polyline is shown on (``start <= f < end``).
        log_times_ns: (M,) int64 log time of each polyline's message.
        radius_m: half the line width.
    """

    points: NDArray[np.float32]
    counts: NDArray[np.int64]
    closed: bool
    colors: NDArray[np.float32]
    start_frame: NDArray[np.int32]
    end_frame: NDArray[np.int32]
    log_times_ns: NDArray[np.int64]
    radius_m: float

    def edges(self) -> NDArray[np.int32]:
        """(E, 2) int32 vertex pairs of every polyline (closing edges included where ``closed``)."""
        return polyline_edges(self.counts, self.closed)


def polyline_edges(counts: ArrayLike, closed: bool) -> NDArray[np.int32]:
    """(E, 2) vertex pairs of polylines of ``counts`` points stored one after another (closing edges where
    ``closed`` and a polyline has at least 3 points)."""
    sizes = np.asarray(counts, dtype=np.int64).reshape(-1)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    total = int(sizes.sum())
    starts = np.arange(total, dtype=np.int64)
    last = np.zeros(total, bool)
    last[(offsets + sizes - 1)[sizes > 0]] = True
    pairs = np.stack([starts[~last], starts[~last] + 1], axis=1)
    if closed:
        loops = sizes >= 3
        pairs = np.concatenate([pairs, np.stack([(offsets + sizes - 1)[loops], offsets[loops]], axis=1)])
    out: NDArray[np.int32] = pairs.astype(np.int32)
    return out


def plan_lines(topic: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """One topic of paths or polygons -> a ``"lines"`` track (see the module docstring)."""
    options = context.options.for_topic(topic.topic)
    counts = DisplayCounts(messages=len(topic.messages))
    shown = context.shown_messages(topic.log_times_ns, options.decay_s, options.time_stride_s)
    messages = [topic.messages[int(i)] for i in shown]
    T = context.message_transforms(messages, topic.log_times_ns[shown])
    resolved = np.isfinite(T).all(axis=(1, 2))
    polylines = []
    for message, T_world, ok in zip(messages, T, resolved, strict=True):
        local = np.asarray(message.positions if topic.msgtype == PATH_TYPE else message.points, np.float64)
        counts.points_in += local.shape[0]
        if ok:
            polylines.append((local.reshape(-1, 3) @ T_world[:3, :3].T + T_world[:3, 3]).astype(np.float32))
    log_times = topic.log_times_ns[shown[resolved]]
    first, stop = context.spans(log_times, options.decay_s)
    start_frame, end_frame = context.blender_frames(first, stop)
    color = options.flat_rgba(PATH_GREEN)
    geometry = PolylineSet(
        points=np.concatenate(polylines) if polylines else np.zeros((0, 3), np.float32),
        counts=np.array([p.shape[0] for p in polylines], dtype=np.int64),
        closed=topic.msgtype == POLYGON_STAMPED_TYPE,
        colors=np.repeat(color[None].astype(np.float32), len(polylines), axis=0),
        start_frame=start_frame, end_frame=end_frame, log_times_ns=log_times, radius_m=options.line_diameter_m / 2)
    counts.kept = len(polylines)
    counts.skipped_unresolved = int((~resolved).sum())
    counts.points_kept = int(geometry.counts.sum())
    counts.skipped_stride = counts.messages - counts.kept - counts.skipped_unresolved
    problems: list[str] = []
    report_unresolved(problems, topic.topic, {m.frame_id for m, ok in zip(messages, resolved, strict=True) if not ok},
                      context.fixed_frame, counts.skipped_unresolved)
    return DisplayTrack(topic.topic, topic.msgtype, LINES_KIND, geometry, counts, problems)


PLANNERS = {PATH_TYPE: plan_lines, POLYGON_STAMPED_TYPE: plan_lines}
