"""What every world display planner reads and gives (pure): :class:`DisplayMessages` in, :class:`DisplayTrack` out,
with the shared :class:`DisplayOptions` and the :class:`DisplayContext` that poses messages and maps times to frames.

Conventions, the same for every display kind:

- A message is posed with TF at its header stamp put on the log-time axis (``stamp_ns + header_to_log_ns``; a
  stamp of 0 means "latest", i.e. the log time), as RViz's message filter does. A message whose frame cannot be
  resolved there is skipped and counted (``counts.skipped_unresolved``) and reported once in ``problems``.
- Geometry is in WORLD (fixed-frame) coordinates. Each element (a message's points, a path, an arrow) is shown on
  the Blender frames ``start_frame <= f < end_frame``; :data:`SHOWN_FOREVER` ends nothing.
- A message arriving at log time ``t`` is shown from the first replay frame whose time is ``>= t``; the first frame
  also shows what arrives before the second (:mod:`~apollo_blender_core.planning.frame_time`). Decay 0 keeps it
  until the next kept message of its topic; a decay of ``d`` seconds keeps it while the frame's time is
  ``< t + d``; :data:`DECAY_ALL` (``--decay all``) keeps every message to the end. An element shown on no frame is
  dropped before any geometry is computed for it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import COLOR_MAPS, contrasting, srgb_to_linear
from apollo_blender_core.planning.frame_time import arrival_stamps
from apollo_blender_core.planning.markers.model import TransformLookup
from apollo_blender_core.session.decode.multiecho import ECHO_MODES
from apollo_blender_core.session.display_reading import DisplayMessages as DisplayMessages  # re-exported

ColorMode = Literal["auto", "rgb", "intensity", "axis", "range", "flat"]
COLOR_MODES = ("auto", "rgb", "intensity", "axis", "range", "flat")
SHOWN_FOREVER = 2**31 - 1
"""``end_frame`` of an element that nothing replaces (the largest value Blender's int attributes hold)."""
COLLECTION_PREFIX = "displays/"
DECAY_ALL = math.inf
"""``decay_s`` of ``--decay all``: every message stays shown from its arrival to the end (the floor plan of a run)."""


def parse_decay(text: str | float) -> float:
    """``decay_s`` from ``--decay`` (or a style file): seconds >= 0, or ``"all"`` (:data:`DECAY_ALL`).

    Raises:
        ReplayError: anything else, naming the value.
    """
    if isinstance(text, str) and text.strip().lower() == "all":
        return DECAY_ALL
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ReplayError(f"decay {text!r}: give seconds >= 0 (0 = until the next message) or 'all'") from None
    if not (math.isfinite(value) and value >= 0):
        raise ReplayError(f"decay {text!r}: give seconds >= 0 (0 = until the next message) or 'all'")
    return value
RVIZ_POINT_SIZE_M = 0.01
RVIZ_LINE_WIDTH_M = 0.03
_PIXEL_SIZED = ("point_size_m", "line_width_m", "arrow_scale")
"""Metre sizes that may be None: the size in pixels then applies."""


@dataclass(frozen=True)
class DisplayOptions:
    """How displays look and how much of them is kept; ``topic_overrides`` changes fields for one topic
    (``{"/scan": {"decay_s": 2.0}}``).

    Attributes:
        decay_s: seconds a message stays shown; 0 (default) = until the next message of its topic;
            :data:`DECAY_ALL` (infinity) = to the end, every message (odometry keeps every arrow then).
        color_mode: ``"auto"`` (default: ``rgb`` when the cloud has colours, else ``intensity`` when it has
            intensities that vary, else ``range`` for scans and ``axis`` for clouds), ``"rgb"``, ``"intensity"``,
            ``"axis"``, ``"range"`` (distance from the sensor) or ``"flat"``.
        color_map: the colour map of intensity, axis and range colouring: ``"turbo"`` (default), ``"viridis"``,
            ``"gray"`` or ``"rainbow"`` (RViz's).
        color_range: (low, high) of the value mapped onto the colour map; None (default) = the
            ``color_percentiles`` of the value over the topic's kept points.
        color_percentiles: (low, high) percentiles taken as the range (default (2, 98)).
        flat_color: sRGB (r, g, b) in 0..1 for flat colouring, lines and arrows; None = the display's default
            (flat points grey, paths and polygons RViz's (25, 255, 0)/255, poses and odometry its (255, 25, 0)/255),
            darkened or lightened where needed to stand out against ``background_srgb`` (a contrast ratio of 3).
        background_srgb: the colour of the picture's background, sRGB (default white, the paper look's).
        alpha: opacity 0..1 multiplied into every colour.
        axis: ``"x"``, ``"y"`` or ``"z"`` (default: height) for axis colouring, in the fixed frame.
        point_size_px: point diameter in pixels of the picture (default 3: a fine dot at 300 dpi, 0.25 mm, twice
            Foxglove's 1.5 screen pixels), turned into metres at each display's distance from the camera
            (:mod:`apollo_blender_core.planning.picture`).
        point_size_m: point diameter in metres; None (default) = ``point_size_px``. Without a camera to measure
            pixels with, a pixel size stands for RViz's 0.01 m.
        voxel_size_m: keep one point per cube of this edge (in the fixed frame) per message; 0 (default) = off.
        max_points_per_message: at most this many points per message, picked evenly through it (default 20 000).
        time_stride_s: keep at most one message per this many seconds of log time; 0 (default) = every message.
        max_points_per_topic: total kept points of a topic (default 10 000 000, about 360 MB in Blender); beyond
            it only every k-th message is kept (k grows as needed, reported in the track's problems). A 5-minute
            10 Hz cloud of 30 000 points keeps 20 000 points of every 7th message (8.6 M points).
        line_width_px: width of path and polygon lines in pixels of the picture (default 4: a 1 pt line, 0.35 mm,
            at 300 dpi).
        line_width_m: that width in metres; None (default) = ``line_width_px`` (RViz's 0.03 m without a camera).
        arrow_shaft_length_m, arrow_shaft_radius_m, arrow_head_length_m, arrow_head_radius_m: arrow proportions
            (defaults 1, 0.05, 0.3, 0.1: RViz's Pose display); ``arrow_scale`` multiplies all four.
        arrow_length_px: base to tip of an arrow in pixels of the picture (default 60: about 5 mm at 300 dpi, a
            thirty-second of the figure's width), the proportions kept.
        arrow_scale: the factor on the proportions instead; None (default) = ``arrow_length_px`` (1 without a
            camera: RViz's 1.3 m arrow).
        odometry_keep: odometry arrows kept on screen (default 100, RViz's); 0 = all.
        odometry_position_tolerance_m, odometry_angle_tolerance_rad: an odometry message adds an arrow only when
            it moved this far or turned this much since the last one added (defaults 0.1 and 0.1, RViz's).
        odometry_spacing: and only when it lies at least this many arrow lengths from the last arrow added
            (default 1: trail arrows never overlap into a ribbon); 0 = RViz's tolerances alone.
        map_color_scheme: ``"auto"`` (default: costmap for topics naming one), ``"map"``, ``"costmap"`` or ``"raw"``.
        max_versions: maps, camera images and planned trajectories kept per topic (default 16), evenly picked.
        image_distance_m: how far in front of its camera an image is shown (default 1).
        camera_projection: ``"auto"`` (default: P for rectified image topics), ``"K"`` or ``"P"``.
        trajectory_ghosts: robot copies drawn along each planned trajectory (default 8).
        animate_trajectory: also play each plan with a translucent robot (default False).
        visible: False hides the topic (as a topic override: what a style file's ``visible: false`` gives; the
            topic is then not even read).
        echo: the returns of a multi-echo scan shown: ``"first"`` (default: each ray's first valid return),
            ``"last"`` or ``"all"``.
    """

    decay_s: float = 0.0
    color_mode: ColorMode = "auto"
    color_map: str = "turbo"
    color_range: tuple[float, float] | None = None
    color_percentiles: tuple[float, float] = (2.0, 98.0)
    flat_color: tuple[float, float, float] | None = None
    background_srgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    alpha: float = 1.0
    axis: Literal["x", "y", "z"] = "z"
    point_size_px: float = 3.0
    point_size_m: float | None = None
    voxel_size_m: float = 0.0
    max_points_per_message: int = 20_000
    time_stride_s: float = 0.0
    max_points_per_topic: int = 10_000_000
    line_width_px: float = 4.0
    line_width_m: float | None = None
    arrow_shaft_length_m: float = 1.0
    arrow_shaft_radius_m: float = 0.05
    arrow_head_length_m: float = 0.3
    arrow_head_radius_m: float = 0.1
    arrow_length_px: float = 60.0
    arrow_scale: float | None = None
    odometry_keep: int = 100
    odometry_position_tolerance_m: float = 0.1
    odometry_angle_tolerance_rad: float = 0.1
    odometry_spacing: float = 1.0
    map_color_scheme: str = "auto"
    max_versions: int = 16
    image_distance_m: float = 1.0
    camera_projection: str = "auto"
    trajectory_ghosts: int = 8
    animate_trajectory: bool = False
    visible: bool = True
    echo: str = "first"
    topic_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.color_mode not in COLOR_MODES:
            raise ReplayError(f"display color_mode {self.color_mode!r}: use one of {', '.join(COLOR_MODES)}")
        if self.echo not in ECHO_MODES:
            raise ReplayError(f"display echo {self.echo!r}: use one of {', '.join(ECHO_MODES)}")
        if self.axis not in ("x", "y", "z"):
            raise ReplayError(f"display axis {self.axis!r}: use 'x', 'y' or 'z'")
        if self.color_map not in COLOR_MAPS:
            raise ReplayError(f"display color_map {self.color_map!r}: use one of {', '.join(COLOR_MAPS)}")
        if self.color_range is not None:
            low, high = (float(v) for v in self.color_range)
            if not (np.isfinite(low) and np.isfinite(high) and low < high):
                raise ReplayError(f"display color_range {self.color_range!r}: give two finite numbers, low < high")
        low_pct, high_pct = (float(v) for v in self.color_percentiles)
        if not 0.0 <= low_pct < high_pct <= 100.0:
            raise ReplayError(f"display color_percentiles {self.color_percentiles!r}: give two percentiles, "
                              "0 <= low < high <= 100")
        for name in ("flat_color", "background_srgb"):
            color = getattr(self, name)
            if color is not None and (len(color) != 3 or not all(0.0 <= float(c) <= 1.0 for c in color)):
                raise ReplayError(f"display option {name}={color!r}: give sRGB (r, g, b), each within 0..1")
        for name in ("decay_s", "point_size_m", "voxel_size_m", "time_stride_s", "line_width_m",
                     "arrow_shaft_length_m", "arrow_shaft_radius_m", "arrow_head_length_m", "arrow_head_radius_m",
                     "arrow_scale", "odometry_position_tolerance_m", "odometry_angle_tolerance_rad",
                     "point_size_px", "line_width_px", "arrow_length_px", "odometry_spacing"):
            value = getattr(self, name)
            if (name == "decay_s" and value == DECAY_ALL) or (value is None and name in _PIXEL_SIZED):
                continue
            if not np.isfinite(value) or value < 0:
                raise ReplayError(f"display option {name}={value!r}: must be a finite number >= 0")
        if not 0.0 <= self.alpha <= 1.0:
            raise ReplayError(f"display option alpha={self.alpha!r}: must be within 0..1")
        for name in ("max_points_per_message", "max_points_per_topic"):
            if int(getattr(self, name)) < 1:
                raise ReplayError(f"display option {name}={getattr(self, name)!r}: must be >= 1")
        if self.odometry_keep < 0:
            raise ReplayError(f"display option odometry_keep={self.odometry_keep!r}: must be >= 0 (0 keeps all)")
        known = {f.name for f in dataclasses.fields(self)} - {"topic_overrides"}
        for topic, changes in self.topic_overrides.items():
            unknown = sorted(set(changes) - known)
            if unknown:
                raise ReplayError(f"display options for {topic}: unknown option(s) {unknown}; known: {sorted(known)}")

    def flat_rgba(self, default_srgb: tuple[float, float, float]) -> NDArray[np.float32]:
        """(4,) linear RGBA of a flat display: ``flat_color`` as given, else ``default_srgb`` made to stand out
        against the background (:func:`~apollo_blender_core.model.colors.contrasting`); alpha ``alpha``."""
        srgb = self.flat_color if self.flat_color is not None else contrasting(default_srgb, self.background_srgb)
        rgba: NDArray[np.float32] = np.append(srgb_to_linear(srgb), np.float32(self.alpha)).astype(np.float32)
        return rgba

    def for_topic(self, topic: str) -> DisplayOptions:
        """These options with ``topic``'s overrides applied."""
        changes = self.topic_overrides.get(topic)
        return dataclasses.replace(self, topic_overrides={}, **changes) if changes else self

    @property
    def point_diameter_m(self) -> float:
        """The point size in metres: ``point_size_m``, else RViz's 0.01 m (a pixel size not yet measured)."""
        return RVIZ_POINT_SIZE_M if self.point_size_m is None else self.point_size_m

    @property
    def line_diameter_m(self) -> float:
        """The line width in metres: ``line_width_m``, else RViz's 0.03 m (a pixel size not yet measured)."""
        return RVIZ_LINE_WIDTH_M if self.line_width_m is None else self.line_width_m

    @property
    def arrow_factor(self) -> float:
        """The factor on the arrow proportions: ``arrow_scale``, else 1 (a pixel size not yet measured)."""
        return 1.0 if self.arrow_scale is None else self.arrow_scale

    @property
    def arrow_length_m(self) -> float:
        """Base to tip of an arrow, in metres, at :attr:`arrow_factor`."""
        return (self.arrow_shaft_length_m + self.arrow_head_length_m) * self.arrow_factor


@dataclass
class DisplayCounts:
    """Messages of one topic: ``received`` (in the source), ``skipped_invalid`` (they do not decode or cannot be
    shown: the display rule of ``session.decode.checks``), ``messages`` (decoded, checked and planned), kept (shown
    on some frame), skipped for want of TF, and dropped otherwise (``skipped_stride``: by the time stride, a points
    or versions budget, a tolerance, or because no frame shows them before the next one replaces them); points
    (cells, poses) of the messages read and kept."""

    received: int = 0
    skipped_invalid: int = 0
    messages: int = 0
    kept: int = 0
    skipped_unresolved: int = 0
    skipped_stride: int = 0
    points_in: int = 0
    points_kept: int = 0


def count_read(counts: DisplayCounts, messages: DisplayMessages) -> None:
    """Fill in ``counts`` what the reader saw of the topic: ``received`` and ``skipped_invalid`` (those the
    display rule skipped while reading, added to any the planner skipped), as replay and live both count them."""
    counts.skipped_invalid += messages.skipped
    counts.received = max(messages.received, len(messages.messages) + messages.skipped)


@dataclass(frozen=True)
class DisplayTrack:
    """One topic's display: ``geometry`` is the frozen dataclass of the ``kind`` (see each kind's module)."""

    topic: str
    msgtype: str
    kind: str
    geometry: Any
    counts: DisplayCounts
    problems: list[str] = field(default_factory=list)

    @property
    def collection_name(self) -> str:
        """``displays/<topic without its leading slash>`` (further slashes kept)."""
        return COLLECTION_PREFIX + self.topic.lstrip("/")


@dataclass(frozen=True)
class DisplayContext:
    """Everything a display planner needs besides its messages.

    Attributes:
        frame_stamps_ns: (F,) int64 log time each replay frame shows (sorted).
        frame_numbers: (F,) int64 Blender frame numbers of those frames.
        fixed_frame: the world frame.
        lookup_many: TF ``(target, source, stamps_ns (T,)) -> (T, 4, 4)`` with NaN rows (or None) where unknown;
            None when there is no TF (only messages in the fixed frame are shown).
        header_to_log_ns: add to a header stamp to get log time (``Session.header_to_log_ns``).
        topics: every display topic's messages by name (displays that pair topics: a camera and its images).
        robot: the robot model (``Robot``) planned trajectories are drawn with; None when there is none.
    """

    frame_stamps_ns: NDArray[np.int64]
    frame_numbers: NDArray[np.int64]
    fixed_frame: str
    lookup_many: TransformLookup | None
    header_to_log_ns: int
    options: DisplayOptions
    topics: Mapping[str, DisplayMessages] = field(default_factory=dict)
    robot: Any = None

    def pose_stamps_ns(self, header_stamps_ns: NDArray[np.int64], log_times_ns: NDArray[np.int64]
                       ) -> NDArray[np.int64]:
        """(n,) log-time stamps to look TF up at: header stamp + offset, or the log time where the stamp is 0."""
        header = np.asarray(header_stamps_ns, dtype=np.int64)
        stamps: NDArray[np.int64] = np.where(header == 0, log_times_ns, header + np.int64(self.header_to_log_ns))
        return stamps

    def transforms(self, frame_ids: Sequence[str], stamps_ns: NDArray[np.int64]) -> NDArray[np.float64]:
        """(n, 4, 4) ``T_fixed_frame`` of each message (one lookup per distinct frame); NaN rows where unresolved.
        An empty frame id or the fixed frame itself is the identity."""
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        T = np.full((stamps.size, 4, 4), np.nan)
        names = np.array([f.lstrip("/") for f in frame_ids], dtype=object)
        for frame in set(names.tolist()):
            rows = np.flatnonzero(names == frame)
            if frame in ("", self.fixed_frame.lstrip("/")):
                T[rows] = np.eye(4)
            elif self.lookup_many is not None:
                result = self.lookup_many(self.fixed_frame, frame, stamps[rows])
                if result is not None:
                    T[rows] = np.asarray(result, dtype=np.float64).reshape(rows.size, 4, 4)
        T[~np.isfinite(T).all(axis=(1, 2))] = np.nan
        return T

    def spans(self, log_times_ns: NDArray[np.int64], decay_s: float = 0.0, keep: int = 1
              ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Frame indices ``(first, stop)`` (n,) each of the sorted ``log_times_ns`` is shown on: from the first frame
        whose time is ``>= t`` (the first frame also takes what arrives before the second:
        :func:`~apollo_blender_core.planning.frame_time.arrival_stamps`); with ``decay_s`` > 0 while the frame's
        time is ``< t + decay_s`` (:data:`DECAY_ALL`: to the end), else until the message ``keep`` places later
        arrives (``keep`` 0: never replaced). ``stop`` F: shown to the end."""
        t = np.asarray(log_times_ns, dtype=np.int64).reshape(-1)
        arrivals = arrival_stamps(self.frame_stamps_ns)
        first = np.searchsorted(arrivals, t, side="left").astype(np.int64)
        n_frames = int(arrivals.size)
        if decay_s == DECAY_ALL or (decay_s <= 0 and keep == 0):
            stop = np.full(t.size, n_frames, np.int64)
        elif decay_s > 0:
            ends = t + np.int64(round(decay_s * 1e9))
            stop = np.searchsorted(arrivals, ends, side="left").astype(np.int64)
        else:
            stop = np.append(first[keep:], np.full(min(keep, t.size), n_frames, np.int64))
        return first, stop

    def shown_messages(self, log_times_ns: NDArray[np.int64], decay_s: float = 0.0, time_stride_s: float = 0.0,
                       keep: int = 1) -> NDArray[np.int64]:
        """Indices of the messages worth reading, in log-time order: at most one per ``time_stride_s`` seconds
        (the first of each stride), and only those some frame shows (see :meth:`spans`)."""
        t = np.asarray(log_times_ns, dtype=np.int64).reshape(-1)
        order = np.argsort(t, kind="stable")
        if time_stride_s > 0 and order.size:
            bucket = (t[order] - t[order[0]]) // np.int64(max(round(time_stride_s * 1e9), 1))
            order = order[np.flatnonzero(np.append(True, bucket[1:] != bucket[:-1]))]
        first, stop = self.spans(t[order], decay_s, keep)
        shown: NDArray[np.int64] = order[first < stop].astype(np.int64)
        return shown

    def message_transforms(self, messages: Sequence[Any], log_times_ns: NDArray[np.int64]) -> NDArray[np.float64]:
        """(n, 4, 4) ``T_fixed_frame`` of each message (with ``frame_id`` and ``stamp_ns``) at its header stamp."""
        stamps = np.array([m.stamp_ns for m in messages], dtype=np.int64)
        return self.transforms([m.frame_id for m in messages], self.pose_stamps_ns(stamps, log_times_ns))

    def blender_frames(self, first: NDArray[np.int64], stop: NDArray[np.int64]
                       ) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Frame indices (``first`` shown, ``stop`` the first not shown; F = never stops) as Blender
        ``(start_frame, end_frame)`` int32 arrays."""
        numbers = np.append(np.asarray(self.frame_numbers, dtype=np.int64), SHOWN_FOREVER)
        return numbers[first].astype(np.int32), numbers[stop].astype(np.int32)


PlanDisplay = Callable[[DisplayMessages, DisplayContext], DisplayTrack]
"""A display planner: one topic's messages -> its track (registered per message type)."""


def report_unresolved(problems: list[str], topic: str, frames: set[str], fixed_frame: str, skipped: int) -> None:
    """Add the one line telling that ``skipped`` messages of ``topic`` had no transform to the fixed frame."""
    if skipped:
        problems.append(f"{topic}: {skipped} message(s) in frame(s) {sorted(frames)} have no transform to the "
                        f"fixed frame {fixed_frame!r} at their header stamp; they are not shown. Record /tf and "
                        "/tf_static, or pass --fixed-frame")
