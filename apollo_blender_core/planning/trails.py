"""Trails (pure): the path a TF frame's or robot link's origin takes over the replay, as a tube coloured by time.

:func:`plan_trails` returns one :class:`~.displays.DisplayTrack` of kind :data:`TRAIL_KIND` per frame, its geometry a
:class:`~.displays.lines.PolylineSet` of the segments between consecutive kept positions, each segment shown from
the frame of its later end to the end of the replay (the trail grows as the replay plays) and coloured by when it
was reached, from the start to the end of the replay, on the displays' colour map (turbo by default: dark blue at
the start through cyan, green and yellow to dark red at the end). The positions are those of the replay's frames,
exactly: a robot link's from the planned base pose and joint states (forward kinematics), any other frame's from
TF, interpolated at the frame's time. Frames where the origin moved less than :data:`TRAIL_STEP_SHARE` of the
trail's extent since the last kept position are left out, so a robot standing still adds nothing and a trail keeps
at most about :data:`MAX_TRAIL_POINTS` points.

By default (:func:`default_trail_frames`) the moving root of a mobile robot gets a trail: the root link of each
robot whose base TF drives, else a TF frame ``base_link`` (then ``base_footprint``), else the child frame of the
first odometry topic (a log without TF), when it moves more than :data:`MIN_TRAIL_M` in the fixed frame.

A figure's default (:func:`figure_trail_frames`, ``plan_scene(default_trails="figure")``) adds the tool of every
robot whose base does not get one: the leaf link with the most moving joints between it and the root (ties: the one
whose origin travels furthest over the replay, :func:`tool_link`), when it moves more than :data:`MIN_TOOL_TRAIL_M`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import color_map_linear
from apollo_blender_core.planning.displays.lines import PolylineSet
from apollo_blender_core.planning.displays.model import SHOWN_FOREVER, DisplayCounts, DisplayMessages, DisplayTrack

TRAIL_KIND = "trail"
TRAIL_PREFIX = "trail/"
"""A trail's track topic is ``trail/<frame>``; its collection ``displays/trail/<frame>``."""
TRAIL_RADIUS_M = 0.015
"""Half the tube's width (by default the width of a Path display's line)."""
TRAIL_COLOR_MAP = "turbo"
MIN_TRAIL_M = 0.5
"""A default trail is drawn only for a frame whose origin spans more than this in the fixed frame."""
TRAIL_STEP_SHARE = 1e-4
"""Kept positions are at least this share of the trail's extent apart ..."""
MAX_TRAIL_POINTS = 20_000
"""... and more apart when the trail would keep more points than this."""
MIN_TOOL_TRAIL_M = 0.01
"""A figure's default tool trail is drawn only for a tool whose origin spans more than this."""
TOOL_SAMPLES = 600
"""Frames (evenly spread, both ends included) on which :func:`tool_link` measures how far each leaf travels."""
DEFAULT_TRAIL_FRAMES = ("base_link", "base_footprint")
"""TF frames that get a trail by default when no robot is replayed (REP 105's names of a mobile base)."""

Lookup = Callable[[str, str, NDArray[np.int64]], Any]
"""TF ``(target, source, stamps_ns) -> (T, 4, 4)`` with NaN rows where unknown, or None when not connected."""


def trail_frame(track: DisplayTrack) -> str:
    """The frame a trail track follows."""
    return track.topic[len(TRAIL_PREFIX):]


def frame_positions(frame: str, replay: Any, lookup: Lookup | None, odometry: Sequence[DisplayMessages] = (),
                    header_to_log_ns: int = 0) -> NDArray[np.float64] | None:
    """(F, 3) the origin of ``frame`` in the fixed frame on every replay frame: a link of a replayed robot from its
    base pose and joints, else TF interpolated at the frames' times, else an ``odometry`` topic whose child frame it
    is (its poses interpolated at the frames' times, posed in the fixed frame with TF at their header stamps; a log
    without TF but with odometry); held before and after the samples, and where TF cannot place it at the nearest
    earlier (else first) known position. None when none of these knows the frame."""
    name = frame.lstrip("/")
    for motion in replay.robots:
        links = [str(link.name) for link in motion.robot.links]  # the order of the forward kinematics' poses
        if name in links:
            T_root_link = motion.robot.fk(np.asarray(motion.q, np.float64))[:, links.index(name)]
            T = np.asarray(motion.T_fixed_root, np.float64) @ T_root_link
            return np.ascontiguousarray(T[:, :3, 3])
    if name == replay.fixed_frame.lstrip("/"):
        return np.zeros((replay.num_frames, 3))
    T = None if lookup is None else lookup(replay.fixed_frame, name, np.asarray(replay.stamps_ns, np.int64))
    if T is not None:
        return _held(np.array(np.asarray(T, np.float64)[:, :3, 3]))
    for topic in odometry:
        if any(str(m.child_frame_id).lstrip("/") == name for m in topic.messages):
            return _odometry_positions(name, topic, replay, lookup, header_to_log_ns)
    return None


def _held(positions: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``positions (F, 3)`` with rows that are not finite held at the nearest earlier (else first) finite row."""
    known = np.isfinite(positions).all(axis=1)
    if not known.any():
        return None
    index = np.maximum.accumulate(np.where(known, np.arange(known.size), -1))
    index[index < 0] = int(np.flatnonzero(known)[0])
    held: NDArray[np.float64] = positions[index]
    return held


def _odometry_positions(child: str, topic: DisplayMessages, replay: Any, lookup: Lookup | None,
                        header_to_log_ns: int) -> NDArray[np.float64] | None:
    """The child frame's positions of an odometry topic, in the fixed frame, interpolated onto the replay frames."""
    rows = [i for i, m in enumerate(topic.messages) if str(m.child_frame_id).lstrip("/") == child]
    messages = [topic.messages[i] for i in rows]
    log_ns = np.asarray(topic.log_times_ns, np.int64)[rows]
    header = np.array([m.stamp_ns for m in messages], np.int64)
    stamps = np.where(header == 0, log_ns, header + np.int64(header_to_log_ns))
    local = np.array([m.position for m in messages], np.float64).reshape(-1, 3)
    world = np.full_like(local, np.nan)
    fixed = replay.fixed_frame.lstrip("/")
    for frame in {str(m.frame_id).lstrip("/") for m in messages}:
        mine = np.flatnonzero([str(m.frame_id).lstrip("/") == frame for m in messages])
        T = (np.broadcast_to(np.eye(4), (mine.size, 4, 4)) if frame in ("", fixed) else
             None if lookup is None else lookup(replay.fixed_frame, frame, stamps[mine]))
        if T is not None:
            T = np.asarray(T, np.float64)
            world[mine] = np.einsum("nij,nj->ni", T[:, :3, :3], local[mine]) + T[:, :3, 3]
    ok = np.isfinite(world).all(axis=1)
    if not ok.any():
        return None
    order = np.argsort(stamps[ok], kind="stable")
    times, points = (stamps[ok][order] - stamps[ok][order][0]).astype(np.float64), world[ok][order]
    at = (np.asarray(replay.stamps_ns, np.int64) - stamps[ok][order][0]).astype(np.float64)
    return np.stack([np.interp(at, times, points[:, axis]) for axis in range(3)], axis=1)


def kept_positions(positions: NDArray[np.float64]) -> NDArray[np.int64]:
    """Indices (sorted, first and last included) of the positions a trail keeps: each at least a step from the
    last kept one (see :data:`TRAIL_STEP_SHARE` and :data:`MAX_TRAIL_POINTS`)."""
    n = positions.shape[0]
    if n <= 2:
        return np.arange(n, dtype=np.int64)
    extent = float(np.max(np.ptp(positions, axis=0)))
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
    step = max(TRAIL_STEP_SHARE * extent, float(travelled[-1]) / MAX_TRAIL_POINTS, 1e-12)
    kept = [0]
    last = positions[0]
    for k in np.flatnonzero(np.diff(np.floor(travelled / step)) > 0) + 1:  # candidates: a step of path further
        if np.linalg.norm(positions[k] - last) >= step:
            kept.append(int(k))
            last = positions[k]
    if kept[-1] != n - 1:
        kept.append(n - 1)
    return np.asarray(kept, dtype=np.int64)


def plan_trail(frame: str, positions: NDArray[np.float64], frame_numbers: NDArray[np.int64], *,
               radius_m: float = TRAIL_RADIUS_M, color_map: str = TRAIL_COLOR_MAP, alpha: float = 1.0) -> DisplayTrack:
    """The trail track of ``frame`` from its ``positions (F, 3)`` on the replay's ``frame_numbers (F,)``."""
    numbers = np.asarray(frame_numbers, np.int64).reshape(-1)
    keep = kept_positions(np.asarray(positions, np.float64))
    points = np.asarray(positions, np.float64)[keep]
    n_segments = max(len(keep) - 1, 0)
    ends = np.stack([points[:-1], points[1:]], axis=1).reshape(-1, 3) if n_segments else np.zeros((0, 3))
    times = keep[1:] / max(numbers.size - 1, 1)  # when each segment's later end is reached, 0..1 over the replay
    colors = np.empty((n_segments, 4), np.float32)
    colors[:, :3] = color_map_linear(color_map, np.asarray(times, np.float64))
    colors[:, 3] = alpha
    starts = numbers[keep[1:]].astype(np.int32)
    geometry = PolylineSet(points=ends.astype(np.float32), counts=np.full(n_segments, 2, np.int64), closed=False,
                           colors=colors, start_frame=starts, end_frame=np.full(n_segments, SHOWN_FOREVER, np.int32),
                           log_times_ns=np.zeros(n_segments, np.int64), radius_m=float(radius_m))
    counts = DisplayCounts(messages=int(numbers.size), kept=int(keep.size), points_in=int(numbers.size),
                           points_kept=int(keep.size))
    return DisplayTrack(TRAIL_PREFIX + frame.lstrip("/"), "", TRAIL_KIND, geometry, counts)


def trail_length_m(track: DisplayTrack) -> float:
    """The length of a trail track's path, metres."""
    ends = np.asarray(track.geometry.points, np.float64).reshape(-1, 2, 3)
    return float(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1).sum())


def default_trail_frames(replay: Any, tf_frames: Sequence[str], lookup: Lookup | None,
                         odometry: Sequence[DisplayMessages] = (), header_to_log_ns: int = 0) -> list[str]:
    """The frames that get a trail when none are asked for (see the module docstring)."""
    candidates = [str(m.robot.root_link) for m in replay.robots if m.base_from_tf]
    if not replay.robots:
        known = {f.lstrip("/") for f in tf_frames}
        candidates = [name for name in DEFAULT_TRAIL_FRAMES if name in known][:1]
        if not candidates:  # no mobile base in TF: the frame an odometry topic follows
            children = [str(m.child_frame_id).lstrip("/") for topic in odometry for m in topic.messages[:1]]
            candidates = [c for c in children if c][:1]
    chosen = []
    for frame in candidates:
        positions = frame_positions(frame, replay, lookup, odometry, header_to_log_ns)
        if positions is not None and float(np.max(np.ptp(positions, axis=0))) > MIN_TRAIL_M:
            chosen.append(frame)
    return chosen


def plan_trails(replay: Any, frames: Sequence[str] | None, lookup: Lookup | None, tf_frames: Sequence[str], *,
                odometry: Sequence[DisplayMessages] = (), header_to_log_ns: int = 0,
                radius_m: float = TRAIL_RADIUS_M, color_map: str = TRAIL_COLOR_MAP, alpha: float = 1.0,
                problems: list[str] | None = None, default: str = "base") -> list[DisplayTrack]:
    """One trail track per frame of ``frames`` (None: the default of ``default``, :data:`DEFAULT_TRAILS`),
    ``radius_m`` thick, coloured by time on ``color_map`` with ``alpha``; a frame neither a robot link nor
    placeable by TF in the fixed frame is reported in ``problems`` and skipped."""
    if default not in DEFAULT_TRAILS:
        raise ReplayError(f"unknown default trails {default!r}; choose one of {', '.join(DEFAULT_TRAILS)}")
    chosen = (DEFAULT_TRAILS[default](replay, tf_frames, lookup, odometry, header_to_log_ns) if frames is None
              else list(dict.fromkeys(frames)))
    tracks = []
    for frame in chosen:
        positions = frame_positions(frame, replay, lookup, odometry, header_to_log_ns)
        if positions is None:
            if problems is not None:
                known = sorted({f.lstrip("/") for f in tf_frames} | {str(n) for m in replay.robots
                                                                      for n in m.robot.link_names})
                problems.append(f"--trail {frame}: neither a robot link, a TF frame with a path to the fixed "
                                f"frame {replay.fixed_frame!r} nor an odometry topic's child frame; no trail "
                                f"(frames: {', '.join(known[:12]) or 'none'}{' ...' if len(known) > 12 else ''})")
            continue
        tracks.append(plan_trail(frame, positions, replay.frame_numbers, radius_m=radius_m, color_map=color_map,
                                 alpha=alpha))
    return tracks


def _moving_joints(robot: Any, link: str) -> int:
    """How many joints that move (any type but ``fixed``) lie between ``link`` and the root of ``robot``."""
    count = 0
    joint = robot.parent_joint(link)
    while joint is not None:
        count += joint.type != "fixed"
        joint = robot.parent_joint(joint.parent)
    return count


def tool_link(motion: Any) -> str:
    """The tool of a planned robot (``motion``: a :class:`~.replay.RobotMotion`): of its leaf links (no child
    joint), the one with the most moving joints between it and the root; among those, the one whose origin travels
    furthest in the fixed frame over the replay (measured on up to :data:`TOOL_SAMPLES` frames); then URDF order."""
    robot = motion.robot
    names = [str(name) for name in robot.link_names]
    leaves = [name for name in names if not robot.child_joints(name)]
    most = max(_moving_joints(robot, name) for name in leaves)
    tied = [name for name in leaves if _moving_joints(robot, name) == most]
    if len(tied) == 1:
        return tied[0]
    q = np.asarray(motion.q, np.float64)
    at = np.unique(np.round(np.linspace(0, q.shape[0] - 1, min(q.shape[0], TOOL_SAMPLES)))).astype(np.int64)
    columns = [names.index(name) for name in tied]
    T = np.asarray(motion.T_fixed_root, np.float64)[at][:, None] @ robot.fk(q[at])[:, columns]
    travelled = np.linalg.norm(np.diff(T[:, :, :3, 3], axis=0), axis=2).sum(axis=0)
    return tied[int(np.argmax(travelled))]  # argmax keeps the first of equals: URDF order


def figure_trail_frames(replay: Any, tf_frames: Sequence[str], lookup: Lookup | None,
                        odometry: Sequence[DisplayMessages] = (), header_to_log_ns: int = 0) -> list[str]:
    """The frames a figure draws a trail of when none are asked for: those of :func:`default_trail_frames` (a
    mobile base that moves), then the :func:`tool_link` of every robot whose root got none there, when that tool's
    origin spans more than :data:`MIN_TOOL_TRAIL_M`."""
    chosen = default_trail_frames(replay, tf_frames, lookup, odometry, header_to_log_ns)
    for motion in replay.robots:
        if str(motion.robot.root_link) in chosen or not motion.robot.child_joints(motion.robot.root_link):
            continue
        tool = tool_link(motion)
        positions = frame_positions(tool, replay, lookup)
        if positions is not None and float(np.max(np.ptp(positions, axis=0))) > MIN_TOOL_TRAIL_M:
            chosen.append(tool)
    return chosen


DEFAULT_TRAILS: dict[str, Callable[..., list[str]]] = {"base": default_trail_frames, "figure": figure_trail_frames}
"""The defaults :func:`plan_trails` draws when no frame is asked for: ``base`` (:func:`default_trail_frames`, a
replay's) or ``figure`` (:func:`figure_trail_frames`)."""
