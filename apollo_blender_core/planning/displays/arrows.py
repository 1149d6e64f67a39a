"""Arrow displays (pure): ``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped``, ``PoseArray`` and
``nav_msgs/Odometry`` into one :class:`ArrowSet` per topic.

An arrow points along its pose's x axis: a shaft (cylinder) from the pose's position, then a head (cone) whose tip
lies at ``position + (shaft_length + head_length) * x_axis``. The proportions default to RViz's Pose display
(shaft length 1, shaft radius 0.05, head length 0.3, head radius 0.1, times ``arrow_scale``), coloured
``flat_color`` (by default RViz's (255, 25, 0), made to stand out against the background where it does not:
``DisplayOptions.flat_rgba``).

Poses and pose arrays replace the previous message (or decay after ``decay_s``). Odometry keeps a trail, as RViz
does: a message adds an arrow only when its pose moved at least ``odometry_position_tolerance_m`` or turned at
least ``odometry_angle_tolerance_rad`` (the rotation angle between the two orientations) from the last arrow's
pose in the message frame, and lies at least ``odometry_spacing`` arrow lengths from it (1 by default: RViz's
trail of 1.3 m arrows 0.1 m apart is a ribbon that hides the path), and an arrow disappears when ``odometry_keep``
newer ones have been added.

Arrow sizes default to pixels of the picture (``arrow_length_px``); until they are measured
(:mod:`apollo_blender_core.planning.displays.sizes`) the arrows have RViz's proportions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.model.transforms import pose_matrices
from apollo_blender_core.planning.displays.model import (
    DECAY_ALL,
    DisplayContext,
    DisplayCounts,
    DisplayMessages,
    DisplayOptions,
    DisplayTrack,
    report_unresolved,
)
from apollo_blender_core.session.decode.poses import (
    ODOMETRY_TYPE,
    POSE_ARRAY_TYPE,
    POSE_STAMPED_TYPE,
    POSE_WITH_COVARIANCE_STAMPED_TYPE,
)

ARROWS_KIND = "arrows"
POSE_RED = (1.0, 25 / 255, 0.0)


@dataclass(frozen=True)
class ArrowSet:
    """The kept arrows of one topic, message after message (in log-time order).

    Attributes:
        T_world_arrow: (N, 4, 4) float64 pose of each arrow in the fixed frame (it points along its x axis).
        counts: (M,) int64 arrows of each kept message (one per odometry arrow).
        colors: (M, 4) float32 linear RGBA of each message's arrows.
        start_frame, end_frame: (M,) int32 Blender frames each message's arrows are shown on.
        log_times_ns: (M,) int64 log time of each kept message.
        shaft_length_m, shaft_radius_m, head_length_m, head_radius_m: the arrow's proportions.
    """

    T_world_arrow: NDArray[np.float64]
    counts: NDArray[np.int64]
    colors: NDArray[np.float32]
    start_frame: NDArray[np.int32]
    end_frame: NDArray[np.int32]
    log_times_ns: NDArray[np.int64]
    shaft_length_m: float
    shaft_radius_m: float
    head_length_m: float
    head_radius_m: float

    @property
    def length_m(self) -> float:
        """Base to tip."""
        return self.shaft_length_m + self.head_length_m

    def tips(self) -> NDArray[np.float64]:
        """(N, 3) tip of every arrow in the fixed frame."""
        tips: NDArray[np.float64] = self.T_world_arrow[:, :3, 3] + self.length_m * self.T_world_arrow[:, :3, 0]
        return tips


def _local_poses(message: Any) -> NDArray[np.float64]:
    """(k, 4, 4) the message's poses in its header frame."""
    if hasattr(message, "positions"):
        return pose_matrices(message.positions, message.orientations)
    return pose_matrices(np.reshape(message.position, (1, 3)), np.reshape(message.orientation, (1, 4)))


def _moved_enough(messages: Sequence[Any], options: DisplayOptions) -> NDArray[np.int64]:
    """Indices of the odometry messages that add an arrow: RViz's position and angle tolerances, and at least
    ``odometry_spacing`` arrow lengths from the last arrow added (so that the trail stays readable)."""
    spacing = options.odometry_spacing * options.arrow_length_m
    added: list[int] = []
    for i, message in enumerate(messages):
        if added:
            last = messages[added[-1]]
            moved = float(np.linalg.norm(np.subtract(message.position, last.position)))
            q, q_last = (np.asarray(m.orientation, np.float64) for m in (message, last))
            cosine = abs(float(q @ q_last)) / max(float(np.linalg.norm(q) * np.linalg.norm(q_last)), 1e-12)
            turned = 2.0 * float(np.arccos(min(cosine, 1.0)))
            if moved < options.odometry_position_tolerance_m and turned < options.odometry_angle_tolerance_rad:
                continue
            if moved < spacing:
                continue
        added.append(i)
    return np.array(added, dtype=np.int64)


def plan_arrows(topic: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """One topic of poses, pose arrays or odometry -> an ``"arrows"`` track (see the module docstring)."""
    options = context.options.for_topic(topic.topic)
    counts = DisplayCounts(messages=len(topic.messages))
    odometry = topic.msgtype == ODOMETRY_TYPE
    if odometry:  # every message is read: the trail depends on each one
        shown = np.argsort(topic.log_times_ns, kind="stable").astype(np.int64)
    else:
        shown = context.shown_messages(topic.log_times_ns, options.decay_s, options.time_stride_s)
    messages = [topic.messages[int(i)] for i in shown]
    T = context.message_transforms(messages, topic.log_times_ns[shown])
    resolved = np.isfinite(T).all(axis=(1, 2))
    unresolved = {m.frame_id for m, ok in zip(messages, resolved, strict=True) if not ok}
    counts.skipped_unresolved = int((~resolved).sum())
    rows = np.flatnonzero(resolved)
    if odometry:
        rows = rows[_moved_enough([messages[i] for i in rows], options)]
    log_times = topic.log_times_ns[shown[rows]]
    keep = options.odometry_keep if odometry else 1
    if odometry and options.decay_s == DECAY_ALL:
        keep = 0  # the whole trail up to the frame
    first, stop = context.spans(log_times, 0.0 if odometry else options.decay_s, keep)
    on_screen = first < stop
    rows, first, stop, log_times = rows[on_screen], first[on_screen], stop[on_screen], log_times[on_screen]
    poses = [T[i] @ _local_poses(messages[i]) for i in rows]
    counts.points_in = sum(len(getattr(m, "positions", [0])) for m in messages)
    start_frame, end_frame = context.blender_frames(first, stop)
    color = options.flat_rgba(POSE_RED)
    s = options.arrow_factor
    geometry = ArrowSet(
        T_world_arrow=np.concatenate(poses) if poses else np.zeros((0, 4, 4)),
        counts=np.array([p.shape[0] for p in poses], dtype=np.int64),
        colors=np.repeat(color[None], len(poses), axis=0),
        start_frame=start_frame, end_frame=end_frame, log_times_ns=log_times,
        shaft_length_m=options.arrow_shaft_length_m * s, shaft_radius_m=options.arrow_shaft_radius_m * s,
        head_length_m=options.arrow_head_length_m * s, head_radius_m=options.arrow_head_radius_m * s)
    counts.kept = len(poses)
    counts.points_kept = int(geometry.counts.sum())
    counts.skipped_stride = counts.messages - counts.kept - counts.skipped_unresolved
    problems: list[str] = []
    report_unresolved(problems, topic.topic, unresolved, context.fixed_frame, counts.skipped_unresolved)
    return DisplayTrack(topic.topic, topic.msgtype, ARROWS_KIND, geometry, counts, problems)


PLANNERS = {
    POSE_STAMPED_TYPE: plan_arrows,
    POSE_WITH_COVARIANCE_STAMPED_TYPE: plan_arrows,
    POSE_ARRAY_TYPE: plan_arrows,
    ODOMETRY_TYPE: plan_arrows,
}
