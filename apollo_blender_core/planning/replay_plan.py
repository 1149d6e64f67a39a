"""Replay planning (pure): session time onto frames, joint states resampled per frame, bases from TF, markers.

``plan_replay(session, robot, options)`` returns a :class:`ReplayPlan` of numpy arrays that the Blender layer
(:mod:`apollo_blender_core.blender.replay_scene`) keys as they are. Frame ``k`` (Blender frame ``frame_start + k``)
shows the source log time ``stamps_ns[k] = t0 + k * speed / fps`` seconds, with ``t0`` the start of the replay
span plus ``start_s``. The span covers the topics that move something (joint states, TF, markers), never latched
or one-off topics such as ``/robot_description``, whose log time may lie anywhere (:func:`replay_span`). A span
that would need more than :data:`MAX_FRAMES` frames is refused before anything is allocated.

Joint states are resampled in joint space: continuous joints are unwrapped first (so a wheel turning past pi
does not spin back), a gap longer than ``max_gap_s`` is held rather than interpolated, nothing is extrapolated
(before the first sample the first is held, after the last the last), non-finite positions are dropped with a
warning and non-monotonic stamps are sorted with a warning.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import OptionError, ReplayError
from apollo_blender_core.planning.inputs import JointStatesLike, SessionLike, TransformTree
from apollo_blender_core.planning.markers import (
    DEFAULT_MAX_POINTS,
    MarkerTimeline,
    MarkerTimelineBuilder,
    build_marker_timeline,
)

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot
    from apollo_blender_core.session.display_reading import DisplayMessages

FloatArray = NDArray[np.float64]
NS_PER_S = 1_000_000_000
#: The most frames a replay plans (over 18 hours at 30 fps), and the most bytes its per-frame arrays may take.
MAX_FRAMES = 2_000_000
MAX_PLAN_BYTES = 2 << 30
#: Message types whose topics move something in the scene (``/msg/`` left out, so ROS 1 names match too).
MOVING_TYPES = frozenset({"sensor_msgs/JointState", "tf2_msgs/TFMessage", "tf/tfMessage",
                          "visualization_msgs/Marker", "visualization_msgs/MarkerArray"})
STATIC_TOPICS = frozenset({"/tf_static", "tf_static"})


@dataclass(frozen=True)
class ReplayOptions:
    """How session time becomes frames.

    Attributes:
        fps: frames per second of the scene.
        start_s, end_s: the replayed window in seconds from the start of :func:`replay_span` (None: from its
            start / to its end).
        speed: source seconds per scene second (0.5 = slow motion, 2 = twice as fast).
        fixed_frame: the TF frame the scene is expressed in (None: the TF root that reaches the robot).
        max_gap_s: joint-state gaps longer than this are held, shorter ones interpolated.
        frame_start: the Blender frame number of the first frame.
        max_marker_points: markers with more points are thinned (with a warning).
    """

    fps: float = 30.0
    start_s: float | None = None
    end_s: float | None = None
    speed: float = 1.0
    fixed_frame: str | None = None
    max_gap_s: float = 1.0
    frame_start: int = 1
    max_marker_points: int = DEFAULT_MAX_POINTS

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ReplayError(f"fps must be a positive number, got {self.fps}")
        if not (np.isfinite(self.speed) and self.speed > 0):
            raise ReplayError(f"speed must be a positive number (0.5 = slow motion), got {self.speed}")
        for name in ("start_s", "end_s"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value >= 0):
                raise ReplayError(f"{name.replace('_s', '')} must be seconds >= 0 from the replay's start, got {value}")
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise ReplayError(f"end ({self.end_s} s) must be after start ({self.start_s} s)")
        if self.max_gap_s <= 0:
            raise ReplayError(f"max_gap_s must be positive, got {self.max_gap_s}")


@dataclass
class RobotMotion:
    """One robot's motion on the replay frames (F frames).

    ``q`` (F, robot.num_dofs) joint positions, radians/metres; ``T_fixed_root`` (F, 4, 4) the root link in the
    fixed frame (identity when TF does not know the root link); ``base_from_tf`` whether TF drove it.
    """

    robot: Robot
    q: FloatArray
    T_fixed_root: FloatArray
    base_from_tf: bool
    matched_names: list[str] = field(default_factory=list)
    unmatched_dofs: list[str] = field(default_factory=list)


@dataclass
class ReplayPlan:
    """Everything the Blender layer needs, as numpy arrays on F frames."""

    options: ReplayOptions
    fixed_frame: str
    frame_numbers: NDArray[np.int64]
    stamps_ns: NDArray[np.int64]
    robots: list[RobotMotion]
    markers: MarkerTimeline
    problems: list[str] = field(default_factory=list)
    fixed_frame_reason: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.stamps_ns.size)

    @property
    def frame_end(self) -> int:
        return int(self.frame_numbers[-1])


@dataclass(frozen=True)
class TopicSpan:
    """The log times ``first_ns..last_ns`` of one topic that moves something."""

    topic: str
    first_ns: int
    last_ns: int


def replay_span(session: SessionLike) -> tuple[int, int, list[TopicSpan]]:
    """``(start_ns, end_ns, topics)``: the log times a replay covers and the topics they come from.

    Those are the topics of :data:`MOVING_TYPES` (not ``/tf_static``) with messages; latched ones (transient
    local) and ones with a single message count only when nothing else moves. Without topic information (or
    without any moving topic) it is the session's ``start_ns..end_ns``.
    """
    moving = [info for name, info in session.topics.items()
              if str(info.type).replace("/msg/", "/") in MOVING_TYPES and name not in STATIC_TOPICS
              and int(info.count) > 0]
    steady = [info for info in moving if int(info.count) > 1 and "transient_local" not in str(info.qos)]
    chosen = steady or moving
    if not chosen:
        return int(session.start_ns), int(session.end_ns), []
    spans = [TopicSpan(str(info.name), int(info.first_ns), int(info.last_ns)) for info in chosen]
    return min(t.first_ns for t in spans), max(t.last_ns for t in spans), spans


def frame_count(start_ns: int, end_ns: int, fps: float, speed: float = 1.0) -> int:
    """How many frames :func:`frame_stamps` returns for this window (computed, nothing allocated)."""
    if end_ns < start_ns:
        raise ReplayError(f"the replay window ends ({end_ns} ns) before it starts ({start_ns} ns)")
    step_ns = speed * NS_PER_S / fps
    # the last frame reaches the end of the window (so the final state is shown), nothing is extrapolated there
    steps = int(np.floor((end_ns - start_ns) / step_ns + 1e-9))
    if start_ns + round(steps * step_ns) < end_ns:
        steps += 1
    return steps + 1


def frame_stamps(start_ns: int, end_ns: int, fps: float, speed: float = 1.0) -> NDArray[np.int64]:
    """(F,) int64 source log times of frames ``1 / fps`` apart from ``start_ns`` until one reaches ``end_ns``.

    Raises:
        ReplayError: the window ends before it starts, or needs more than :data:`MAX_FRAMES` frames.
    """
    count = frame_count(start_ns, end_ns, fps, speed)
    if count > MAX_FRAMES:
        raise ReplayError(f"{(end_ns - start_ns) / NS_PER_S:.0f} s at {fps:g} fps (speed {speed:g}) would take "
                          f"{count:,} frames, more than {MAX_FRAMES:,}; shorten the window or lower fps/raise speed")
    step_ns = speed * NS_PER_S / fps
    stamps: NDArray[np.int64] = start_ns + np.round(np.arange(count) * step_ns).astype(np.int64)
    return stamps


#: A frame range as given: ``(A, B)``, inclusive; None = that end of the frames; negatives count from the end.
FrameSpan = tuple[int | None, int | None]


def parse_frame_range(text: str | None) -> FrameSpan:
    """``"A:B"`` -> ``(A, B)``: the one reading of a frame range (``--frames``), checked before the frames are
    known. Inclusive Blender frames; negatives count from the end (-1 = the last); ``"A"`` = ``"A:A"``; an empty
    side = that end; None = every frame.

    Raises:
        OptionError: text that is not ``A:B`` of integers, or whose end is before its start.
    """
    if text is None:
        return None, None
    parts = text.split(":")
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2:
        raise OptionError(f"the frame range must be A:B (e.g. 1:120, 10:, -1:-1), got {text!r}")
    try:
        a, b = (int(part) if part.strip() else None for part in parts)
    except ValueError:
        raise OptionError(f"the frame range must be integers A:B, got {text!r}") from None
    if a is not None and b is not None and (a < 0) == (b < 0) and b < a:
        raise OptionError(f"the frame range {text} ends before it starts")
    return a, b


def absolute_frames(wanted: FrameSpan, first: int, last: int) -> tuple[int, int]:
    """``wanted`` (from :func:`parse_frame_range`) as absolute frames of ``first..last``, not clipped."""
    def absolute(value: int | None, default: int) -> int:
        return default if value is None else last + 1 + value if value < 0 else value

    return absolute(wanted[0], first), absolute(wanted[1], last)


def frame_range(frames: str | FrameSpan | None, first: int, last: int) -> tuple[int, int] | None:
    """``frames`` (``"A:B"`` or what :func:`parse_frame_range` read) -> absolute frames clipped to
    ``first..last``; None for None.

    Raises:
        OptionError: text that is not a frame range.
        ReplayError: an end before the start, or a range outside the frames.
    """
    if frames is None:
        return None
    wanted = parse_frame_range(frames) if isinstance(frames, str) else frames
    a, b = absolute_frames(wanted, first, last)
    shown = _shown(wanted)
    if b < a:
        raise ReplayError(f"--frames {shown}: the end is before the start")
    if b < first or a > last:
        raise ReplayError(f"--frames {shown} is outside the replayed frames {first}..{last} "
                          f"({last - first + 1} frames)")
    return max(a, first), min(b, last)


def _shown(wanted: FrameSpan) -> str:
    return f"{'' if wanted[0] is None else wanted[0]}:{'' if wanted[1] is None else wanted[1]}"


def _check_plan_size(t0: int, t1: int, span_start: int, topics: list[TopicSpan], robots: Sequence[Robot],
                     options: ReplayOptions) -> None:
    """Refuse, before any allocation, a window whose frames would be too many or too large for memory."""
    count = frame_count(t0, t1, options.fps, options.speed)
    bytes_per_frame = 16 + sum(8 * len(r.dof_names) + 128 for r in robots)  # stamps, frame numbers, q, T_base
    if count <= MAX_FRAMES and count * bytes_per_frame <= MAX_PLAN_BYTES:
        return
    def seconds(ns: int) -> str:
        return f"{(ns - span_start) / NS_PER_S:.3f}"

    spans = topics or [TopicSpan("the session", span_start, t1)]
    ranges = "; ".join(f"{t.topic} {seconds(t.first_ns)}..{seconds(t.last_ns)} s" for t in spans[:8])
    raise ReplayError(
        f"replaying {(t1 - t0) / NS_PER_S:,.1f} s of log time at {options.fps:g} fps (speed {options.speed:g}) "
        f"would take {count:,} frames (~{count * bytes_per_frame / 2**30:,.1f} GiB), more than the {MAX_FRAMES:,} "
        f"frames / {MAX_PLAN_BYTES / 2**30:g} GiB allowed. The topics that move something span (seconds from the "
        f"first of their messages): {ranges}. Topics whose times lie far apart usually mix clocks (sim time and "
        "wall time); pick a window with --start/--end (those seconds), or fewer frames with --speed/--fps")


def resample_positions(
    stamps_ns: ArrayLike,
    positions: ArrayLike,
    frame_stamps_ns: ArrayLike,
    *,
    continuous: ArrayLike | None = None,
    max_gap_ns: int = NS_PER_S,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Resample joint positions onto frame stamps, per joint, never extrapolating.

    Args:
        stamps_ns: (N,) int64 sample times, sorted.
        positions: (N, J) float; non-finite entries are treated as absent for that joint.
        frame_stamps_ns: (F,) int64.
        continuous: (J,) bool, joints to unwrap before interpolating (None: none).
        max_gap_ns: a gap between two samples longer than this holds the earlier sample.

    Returns:
        ``(F, J)`` positions and ``(J,)`` whether each joint had any finite sample (others are 0).
    """
    t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    x = np.asarray(positions, dtype=np.float64).reshape(t.size, -1)
    tf = np.asarray(frame_stamps_ns, dtype=np.int64).reshape(-1)
    n_joints = x.shape[1]
    wrap = np.zeros(n_joints, bool) if continuous is None else np.asarray(continuous, bool).reshape(n_joints)
    out = np.zeros((tf.size, n_joints))
    has = np.zeros(n_joints, bool)
    # relative float seconds keep interpolation exact to well under a nanosecond-scale error
    origin = int(t[0]) if t.size else 0
    t_rel = (t - origin).astype(np.float64)
    f_rel = (tf - origin).astype(np.float64)
    for j in range(n_joints):
        ok = np.isfinite(x[:, j])
        if not ok.any():
            continue
        has[j] = True
        tj, xj = t_rel[ok], x[ok, j]
        if wrap[j]:
            xj = np.unwrap(xj)
        i = np.searchsorted(tj, f_rel, side="right") - 1  # last sample at or before each frame
        lo = np.clip(i, 0, tj.size - 1)
        hi = np.clip(i + 1, 0, tj.size - 1)
        dt = tj[hi] - tj[lo]
        alpha = np.where(dt > 0, (f_rel - tj[lo]) / np.where(dt > 0, dt, 1.0), 0.0)
        alpha = np.where((i < 0) | (i >= tj.size - 1) | (dt > max_gap_ns), 0.0, np.clip(alpha, 0.0, 1.0))
        value = xj[lo] + alpha * (xj[hi] - xj[lo])
        out[:, j] = np.where(i < 0, xj[0], value)
    return out, has


def _clean_trajectory(traj: JointStatesLike, problems: list[str]) -> tuple[NDArray[np.int64], list[str], FloatArray]:
    """Sorted, de-duplicated stamps; non-finite values reported. Returns (stamps, names, positions (N, J))."""
    stamps = np.asarray(traj.stamps_ns, dtype=np.int64).reshape(-1)
    names = [str(n) for n in traj.names]
    positions = np.asarray(traj.positions, dtype=np.float64).reshape(stamps.size, len(names))
    if stamps.size > 1 and np.any(np.diff(stamps) < 0):
        problems.append(f"joint state stamps are not monotonic ({int(np.sum(np.diff(stamps) < 0))} steps back); "
                        "sorted them by time")
        order = np.argsort(stamps, kind="stable")
        stamps, positions = stamps[order], positions[order]
    if stamps.size > 1:
        # keep the last sample of equal stamps
        keep = np.concatenate([stamps[1:] != stamps[:-1], [True]])
        stamps, positions = stamps[keep], positions[keep]
    # NaN before a joint's first value means "not published yet" (the reader's convention), not bad data
    finite = np.isfinite(positions)
    seen = np.maximum.accumulate(finite, axis=0) if positions.size else finite
    bad = np.isinf(positions) | (np.isnan(positions) & seen)
    if bad.any():
        worst = [names[j] for j in np.flatnonzero(bad.any(axis=0))[:5]]
        problems.append(f"dropped {int(bad.sum())} non-finite joint positions (NaN/inf) in {', '.join(worst)}"
                        f"{' ...' if int(bad.any(axis=0).sum()) > 5 else ''}; those samples are interpolated over")
        positions = np.where(np.isfinite(positions), positions, np.nan)
    return stamps, names, positions


def _robot_joint_types(robot: Robot) -> dict[str, str]:
    return {str(j.name): str(j.type) for j in robot.joints}


def _dof_is_continuous(robot: Robot) -> NDArray[np.bool_]:
    types = _robot_joint_types(robot)
    return np.array([types.get(name) == "continuous" for name in robot.dof_names], dtype=bool)


def _robot_motion_q(robot: Robot, stamps: NDArray[np.int64], names: list[str], positions: FloatArray,
                    frame_ns: NDArray[np.int64], max_gap_ns: int, problems: list[str]
                    ) -> tuple[FloatArray, list[str], list[str]]:
    dof_names = [str(n) for n in robot.dof_names]
    q = np.zeros((frame_ns.size, len(dof_names)))
    q[:] = robot.zero_configuration()
    column = {name: i for i, name in enumerate(names)}
    matched = [n for n in dof_names if n in column]
    if not names:
        return q, [], dof_names
    if not matched:
        problems.append(
            f"joint names in the session ({', '.join(names[:6])}{' ...' if len(names) > 6 else ''}) match no joint "
            f"of robot {robot.name!r} ({', '.join(dof_names[:6])}{' ...' if len(dof_names) > 6 else ''}); it stays "
            "at its zero pose. Replay with the URDF the session was recorded with (--urdf/--urdd)")
        return q, [], dof_names
    cols = [column[n] for n in matched]
    dof_index = [dof_names.index(n) for n in matched]
    continuous = _dof_is_continuous(robot)[dof_index]
    if stamps.size:
        values, has = resample_positions(stamps, positions[:, cols], frame_ns, continuous=continuous,
                                         max_gap_ns=max_gap_ns)
        q[:, dof_index] = values
        never = [matched[k] for k in np.flatnonzero(~has)]
        if never:
            problems.append(f"joints {', '.join(never)} of {robot.name!r} have no finite position; held at 0")
    unmatched = [n for n in dof_names if n not in column]
    return q, matched, unmatched


def lookup_many_or_nan(tf: TransformTree | None, target: str, source: str, stamps_ns: NDArray[np.int64]
                       ) -> FloatArray | None:
    """(T, 4, 4) ``T_target_source`` at the stamps with NaN rows where TF cannot say; None when never known."""
    if tf is None or stamps_ns.size == 0:
        return None
    result = tf.lookup_many(target, source, stamps_ns)  # None: frames unknown to the tree or not connected
    if result is None:
        return None
    T = np.array(result, dtype=np.float64).reshape(stamps_ns.size, 4, 4)
    bad = ~np.isfinite(T).all(axis=(1, 2))
    T[bad] = np.nan
    return None if bad.all() else T


def _tf_frames(tf: TransformTree | None) -> list[str]:
    return [] if tf is None else [str(f) for f in tf.frames]


def _tf_roots(tf: TransformTree | None) -> list[str]:
    return [] if tf is None else [str(f) for f in tf.roots()]


@dataclass(frozen=True)
class FixedFrameChoice:
    """The fixed frame of a replay and why it was chosen (``reason``, a phrase ``info`` and ``replay`` print)."""

    frame: str
    reason: str


def message_frame_counts(session: object, marker_frames: Mapping[str, int] | None = None) -> dict[str, float]:
    """Messages per header frame (leading slash dropped) of the session's markers and display topics. A display
    topic thinned while reading counts each kept message for ``received / kept`` messages, so ``info`` (which keeps
    the first message of each topic) and ``replay`` weigh topics alike."""
    counts: dict[str, float] = {}
    for frame, count in (marker_frames or {}).items():
        name = str(frame).lstrip("/")
        if name:
            counts[name] = counts.get(name, 0.0) + float(count)
    for topic in (getattr(session, "displays", None) or {}).values():
        kept = len(topic.messages)
        weight = max(int(getattr(topic, "received", 0) or 0), kept) / kept if kept else 0.0
        for message in topic.messages:
            name = str(getattr(message, "frame_id", "") or "").lstrip("/")
            if name:
                counts[name] = counts.get(name, 0.0) + weight
    return counts


def choose_fixed_frame(tf: TransformTree | None, robot_roots: Sequence[str], requested: str | None,
                       stamps: NDArray[np.int64], message_frames: Mapping[str, float] | None = None
                       ) -> FixedFrameChoice:
    """The frame a replay is drawn in.

    In order: ``requested`` (checked against TF); the TF root from which a robot's root link is reached; with a
    robot, the TF root with the most frames, else the robot's root link; without a robot, the frame that shows the
    most display and marker messages (``message_frames``: messages per header frame): a TF root shows the messages
    of every frame of its tree, a frame TF does not know only its own (a bag without TF is drawn in the frame most
    of its messages use, as one would set RViz's fixed frame); ``world`` when nothing names a frame.

    Raises:
        ReplayError: ``requested`` is neither a TF frame nor a robot's root link.
    """
    frames = _tf_frames(tf)
    if requested:
        name = requested.lstrip("/")
        if frames and name not in {f.lstrip("/") for f in frames} and name not in robot_roots:
            raise ReplayError(f"fixed frame {requested!r} is not in the session's TF (frames: "
                              f"{', '.join(sorted(frames)[:12])}); pass one of those to --fixed-frame")
        return FixedFrameChoice(name, "given")
    roots = _tf_roots(tf)
    for root in roots:  # the root from which the robot can be reached
        for link in robot_roots:
            if link in frames and lookup_many_or_nan(tf, root, link, stamps[:1]) is not None:
                return FixedFrameChoice(root, f"the TF root above the robot's {link!r}")
    if robot_roots:
        if roots:
            return FixedFrameChoice(roots[0], "the TF root with the most frames; TF does not reach the robot")
        return FixedFrameChoice(robot_roots[0], "the robot's root link; no TF reaches it")
    counts = {name: float(n) for name, n in (message_frames or {}).items() if n > 0}
    known = set(frames)
    shown = dict.fromkeys(roots, 0.0)
    for frame, n in counts.items():
        tree = (_tf_root_of(tf, frame, stamps) if frame in known else None) or frame
        shown[tree] = shown.get(tree, 0.0) + n
    if not shown:
        return FixedFrameChoice("world", "nothing names a frame")
    best = max(shown, key=lambda k: shown[k])  # the first of equals: TF roots (largest tree first), then frames
    if best in roots and shown[best] > 0:
        return FixedFrameChoice(best, "the TF root whose tree holds most display and marker messages")
    if best in roots:
        return FixedFrameChoice(best, "the TF root with the most frames")
    return FixedFrameChoice(best, "the frame most display and marker messages use; no TF tree joins them")


def _tf_root_of(tf: TransformTree | None, frame: str, at: NDArray[np.int64]) -> str | None:
    """The TF root whose tree holds ``frame`` (itself for a root), None for a frame TF does not know."""
    for root in _tf_roots(tf):
        if root == frame or lookup_many_or_nan(tf, root, frame, at[:1]) is not None:
            return root
    return None


def hidden_display_topics(displays: Mapping[str, DisplayMessages], tf: TransformTree | None, fixed_frame: str
                          ) -> dict[str, str]:
    """Per display topic whose first message cannot be drawn in ``fixed_frame``: why (its frame is not in TF, or
    is in another TF tree). A sketch from each topic's first message, as ``info`` reads it; a replay checks every
    message."""
    fixed = fixed_frame.lstrip("/")
    frames = set(_tf_frames(tf))
    hidden: dict[str, str] = {}
    for topic, messages in displays.items():
        if not len(messages.messages):
            continue
        frame = str(getattr(messages.messages[0], "frame_id", "") or "").lstrip("/")
        if frame in ("", fixed):
            continue
        at = np.asarray(messages.log_times_ns[:1], dtype=np.int64)
        if frame in frames and fixed in frames and lookup_many_or_nan(tf, fixed, frame, at) is not None:
            continue
        if frame not in frames:
            hidden[topic] = f"its frame {frame!r} is not in TF" + ("" if frames else " (the log has no TF)")
        elif fixed not in frames:
            hidden[topic] = f"its frame {frame!r} has no TF path to {fixed!r}"
        else:
            hidden[topic] = (f"its frame {frame!r} is in another TF tree (root {_tf_root_of(tf, frame, at)!r}) "
                             f"than {fixed!r}")
    return hidden


def _hold_nan_rows(T: FloatArray) -> FloatArray:
    """Fill NaN rows with the nearest earlier known row (the first known one before it)."""
    ok = np.isfinite(T).all(axis=(1, 2))
    idx = np.where(ok, np.arange(T.shape[0]), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.flatnonzero(ok)[0])
    idx[idx < 0] = first
    filled: FloatArray = T[idx]
    return filled


def plan_replay(session: SessionLike, robot: Robot | Sequence[Robot] | None = None,
                options: ReplayOptions | None = None, *,
                markers: MarkerTimelineBuilder | None = None) -> ReplayPlan:
    """Plan a replay of ``session`` for one robot, several robots (a sequence) or none (markers only).

    Args:
        session: a :class:`apollo_blender_core.session.Session`, or anything with the fields planning reads
            (:class:`~apollo_blender_core.planning.inputs.SessionLike`).
        robot: a ``Robot``, a sequence of them, or None.
        options: timing and frames; defaults to :class:`ReplayOptions()`.
        markers: the session's markers already fed to a planner while reading
            (``session.marker_stream.read_session_for_replay``); None: ``session.markers`` is planned.

    Raises:
        ReplayError: an impossible window, one that needs too many frames (the message names the moving topics
            and their times) or an unknown ``fixed_frame``. Everything else that cannot be replayed is reported
            in ``plan.problems`` and skipped.
    """
    options = options or ReplayOptions()
    robots: list[Robot] = [] if robot is None else list(robot) if isinstance(robot, Sequence) else [robot]
    problems: list[str] = [str(p) for p in session.problems]
    session_start, session_end, moving = replay_span(session)
    t0 = session_start + round((options.start_s or 0.0) * NS_PER_S)
    t1 = session_end if options.end_s is None else min(session_end, session_start + round(options.end_s * NS_PER_S))
    if t0 > session_end:
        raise ReplayError(f"start {options.start_s} s is past the end of the session "
                          f"({(session_end - session_start) / NS_PER_S:.3f} s long)")
    _check_plan_size(t0, max(t0, t1), session_start, moving, robots, options)
    stamps = frame_stamps(t0, max(t0, t1), options.fps, options.speed)
    frame_numbers = options.frame_start + np.arange(stamps.size, dtype=np.int64)
    tf = session.tf
    if markers is not None:
        frame_counts = dict(markers.frame_counts)
    else:
        frame_counts = {}
        for event in session.markers:
            name = str(event.marker.frame_id)
            frame_counts[name] = frame_counts.get(name, 0) + 1
    choice = choose_fixed_frame(tf, [str(r.root_link) for r in robots], options.fixed_frame, stamps,
                                message_frame_counts(session, frame_counts))
    fixed_frame = choice.frame

    traj = session.joint_states
    if traj is None or np.asarray(traj.stamps_ns).size == 0:
        if robots:
            problems.append("the session has no joint states; the robot stays at its zero pose")
        j_names: list[str] = []
        j_stamps, j_positions = np.zeros(0, np.int64), np.zeros((0, 0))
    else:
        j_stamps, j_names, j_positions = _clean_trajectory(traj, problems)

    motions: list[RobotMotion] = []
    all_matched: set[str] = set()
    for r in robots:
        q, matched, unmatched = _robot_motion_q(r, j_stamps, j_names, j_positions, stamps,
                                                round(options.max_gap_s * NS_PER_S), problems)
        all_matched.update(str(n) for n in r.joint_names)
        root = str(r.root_link)
        T_base = None if root == fixed_frame else lookup_many_or_nan(tf, fixed_frame, root, stamps)
        if T_base is not None:
            if not np.isfinite(T_base).all():
                problems.append(f"TF from {fixed_frame!r} to {root!r} is unknown at some frames (before the first "
                                "transform or in gaps); the base holds its nearest known pose there")
                T_base = _hold_nan_rows(T_base)
            from_tf = True
        else:
            T_base = np.broadcast_to(np.eye(4), (stamps.size, 4, 4)).copy()
            from_tf = False
            if root != fixed_frame and root in _tf_frames(tf):
                problems.append(f"TF has {root!r} but no path to the fixed frame {fixed_frame!r}; the base stays "
                                "at the origin")
        motions.append(RobotMotion(r, q, T_base, from_tf, matched, unmatched))
    if robots and j_names:
        strangers = [n for n in j_names if n not in all_matched]
        if strangers and len(strangers) < len(j_names):
            problems.append(f"{len(strangers)} joint names in the session are not in the robot model, ignored: "
                            f"{', '.join(strangers[:8])}{' ...' if len(strangers) > 8 else ''}")

    lookup = None if tf is None else (lambda target, source, s: lookup_many_or_nan(tf, target, source, s))
    if markers is not None:
        timeline = markers.finish(stamps, fixed_frame=fixed_frame, lookup_many=lookup)
    else:
        timeline = build_marker_timeline(session.markers, stamps, fixed_frame=fixed_frame,
                                         lookup_many=lookup, max_points=options.max_marker_points)
    problems.extend(timeline.problems)
    return ReplayPlan(options, fixed_frame, frame_numbers, stamps, motions, timeline, problems, choice.reason)
