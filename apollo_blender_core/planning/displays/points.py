"""Point displays (pure): ``sensor_msgs/PointCloud2``, ``sensor_msgs/LaserScan`` and ``MultiEchoLaserScan`` (the
returns ``DisplayOptions.echo`` asks for: each ray's first by default, its last, or all) into one :class:`PointSet`
per topic, every kept point in world coordinates with its colour and the frames its message is shown on.

Colours (``DisplayOptions.color_mode``), picked as RViz's colour transformers and Foxglove do, so that nothing is
flat by default:

- ``auto`` (default), per message: ``rgb`` when the cloud has an ``rgb``/``rgba`` field, else ``intensity`` when
  it has intensities that vary, else ``range`` for a laser scan and ``axis`` (height) for a cloud.
- ``rgb``: the cloud's packed ``rgb``/``rgba`` bytes (sRGB, converted to linear for Blender), alpha from ``rgba``.
- ``intensity``, ``axis`` (the fixed-frame x, y or z: ``DisplayOptions.axis``, z by default), ``range`` (each
  point's distance from its message's frame origin, the sensor): the value is normalised with
  ``v = (value - low) / (high - low)`` (clipped to 0..1) and mapped through ``DisplayOptions.color_map`` (turbo by
  default; :mod:`apollo_blender_core.model.colors`). ``low``/``high`` are ``color_range`` when given, else the
  ``color_percentiles`` (2nd and 98th) of that value over every kept point of the topic, so that colours stay the
  same from message to message and a few outliers do not squeeze the rest into one colour. A value that is the
  same everywhere gets the map's middle colour.
- ``flat``: one colour, ``flat_color``, or by default a grey that stands out against the background.

A mode whose field a message lacks (``rgb`` or ``intensity``) falls back to the ``auto`` choice, with a warning.
Each colour-mapped field of a topic gives a :class:`ColorScale` (what ``--legend`` draws).

Decimation, in order: ``time_stride_s`` (messages), ``voxel_size_m`` (one point per voxel of the fixed frame, the
first in the message), ``max_points_per_message`` (evenly spaced through the message), then
``max_points_per_topic``: when the kept points pass it, only every k-th shown message stays, k chosen from the
points seen so far (kept points never exceed the budget, so memory stays bounded whatever the log's length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.model.colors import color_map_linear, srgb_to_linear
from apollo_blender_core.planning.displays.model import (
    DisplayContext,
    DisplayCounts,
    DisplayMessages,
    DisplayOptions,
    DisplayTrack,
    report_unresolved,
)
from apollo_blender_core.session.decode.laserscan import LASER_SCAN_TYPE, LaserScan
from apollo_blender_core.session.decode.multiecho import MULTI_ECHO_LASER_SCAN_TYPE, select_echoes
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE

POINTS_KIND = "points"
_CHUNK = 64  # messages posed with one TF lookup per frame
_BUDGET_FILL = 0.9  # a thinning aims at this share of the points budget, leaving room for larger messages
_PERCENTILE_SAMPLE = 1_000_000  # values a topic's colour range is taken from, evenly picked
FLAT_GREY = (0.35, 0.35, 0.35)
"""sRGB of flat points when no colour is given (stands out on light and dark backgrounds once contrasted)."""


@dataclass(frozen=True)
class ColorScale:
    """How one value of a topic's points maps to colours: what a legend shows.

    Attributes:
        field: ``"intensity"``, ``"height"`` (fixed-frame z), ``"x"``, ``"y"`` or ``"range"``.
        unit: ``"m"`` for positions and ranges, ``""`` for intensities.
        low, high: the values at the two ends of the colour map.
        color_map: one of :data:`~apollo_blender_core.model.colors.COLOR_MAPS`.
        data_low, data_high: the ``color_percentiles`` of the value over the topic's kept points (``low`` and
            ``high`` unless ``color_range`` sets them); NaN where not measured.
    """

    field: str
    unit: str
    low: float
    high: float
    color_map: str
    data_low: float = math.nan
    data_high: float = math.nan


@dataclass(frozen=True)
class PointSet:
    """Every kept point of one topic, message after message (in log-time order).

    Attributes:
        points: (N, 3) float32 metres in the fixed frame.
        colors: (N, 4) float32 linear RGBA.
        counts: (M,) int64 points of each kept message (they follow each other in ``points``).
        start_frame, end_frame: (M,) int32 Blender frames each message is shown on (``start <= f < end``).
        log_times_ns: (M,) int64 log time of each kept message.
        radius_m: point radius (half the point size).
        color_scales: one :class:`ColorScale` per colour-mapped value of the topic (none for rgb or flat points).
    """

    points: NDArray[np.float32]
    colors: NDArray[np.float32]
    counts: NDArray[np.int64]
    start_frame: NDArray[np.int32]
    end_frame: NDArray[np.int32]
    log_times_ns: NDArray[np.int64]
    radius_m: float
    color_scales: tuple[ColorScale, ...] = ()

    def point_frames(self) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """(N,) start and end frame of every point (its message's)."""
        return np.repeat(self.start_frame, self.counts), np.repeat(self.end_frame, self.counts)


def normalise(values: NDArray[Any], low: float, high: float) -> NDArray[np.float64]:
    """``(values - low) / (high - low)`` (not clipped); 0.5 (the middle of a map) where the range is empty."""
    v = np.asarray(values, dtype=np.float64)
    span = float(high) - float(low)
    out: NDArray[np.float64] = (v - low) / span if span > 0 else np.full_like(v, 0.5)
    return out


def value_range(values: NDArray[Any], percentiles: tuple[float, float]) -> tuple[float, float]:
    """The ``percentiles`` (e.g. 2nd and 98th) of the finite ``values`` (at most a million, evenly picked), or
    their min and max when the percentiles are equal; (0, 0) when there are none."""
    v = np.asarray(values).reshape(-1)
    if v.size > _PERCENTILE_SAMPLE:
        v = v[(np.arange(_PERCENTILE_SAMPLE, dtype=np.int64) * v.size) // _PERCENTILE_SAMPLE]
    v = v[np.isfinite(v)]
    if not v.size:
        return 0.0, 0.0
    low, high = np.percentile(v.astype(np.float64), percentiles)
    if low == high:
        low, high = v.min(), v.max()
    return float(low), float(high)


def decimate(points: NDArray[np.float64], voxel_size_m: float, max_points: int) -> NDArray[np.int64]:
    """Indices (sorted) of the points kept: the first of each voxel (``voxel_size_m`` > 0), then at most
    ``max_points`` spaced evenly."""
    keep = np.arange(points.shape[0], dtype=np.int64)
    if voxel_size_m > 0 and keep.size:
        cells = np.floor(points / voxel_size_m).astype(np.int64)
        cells -= cells.min(axis=0)
        extent = cells.max(axis=0) + 1
        flat = (cells[:, 0] * extent[1] + cells[:, 1]) * extent[2] + cells[:, 2]
        keep = np.sort(np.unique(flat, return_index=True)[1]).astype(np.int64)
    if keep.size > max_points:
        keep = keep[(np.arange(max_points, dtype=np.int64) * keep.size) // max_points]
    return keep


def color_field(message: Any, keep: NDArray[np.int64], options: DisplayOptions, warn: set[str]) -> str:
    """The colouring of one message: ``"rgb"``, ``"intensity"``, ``"axis"``, ``"range"`` or ``"flat"`` (see the
    module docstring)."""
    mode = options.color_mode
    has_rgb = getattr(message, "rgb", None) is not None
    intensity = getattr(message, "intensity", None)
    if (mode == "rgb" and not has_rgb) or (mode == "intensity" and intensity is None):
        warn.add(f"color_mode {mode!r} but the messages have no {mode} field: coloured as auto would")
        mode = "auto"
    if mode != "auto":
        return mode
    if has_rgb:
        return "rgb"
    if intensity is not None and keep.size and np.ptp(np.asarray(intensity)[keep]) > 0:
        return "intensity"
    return "range" if isinstance(message, LaserScan) else "axis"


def auto_color_name(message: Any) -> str:
    """What ``auto`` colours a cloud or scan message by, in a legend's words: ``"rgb"``, ``"intensity"``,
    ``"height"`` or ``"range"``."""
    mode = color_field(message, np.arange(len(message.points), dtype=np.int64), DisplayOptions(), set())
    return mode if mode == "rgb" else scale_name(mode, DisplayOptions())[0]


def field_values(message: Any, mode: str, local: NDArray[np.float64], world: NDArray[np.float64],
                 keep: NDArray[np.int64], options: DisplayOptions) -> NDArray[np.float32]:
    """(k,) the values a colour map colours, for the kept points (``local``: in the message's frame, ``world``:
    in the fixed frame, both of the kept points)."""
    if mode == "intensity":
        values: NDArray[np.float32] = np.asarray(message.intensity, dtype=np.float32)[keep]
    elif mode == "range":
        values = np.sqrt(np.sum(local * local, axis=1)).astype(np.float32)
    else:
        values = world[:, "xyz".index(options.axis)].astype(np.float32)
    return values


def direct_colors(message: Any, mode: str, keep: NDArray[np.int64], options: DisplayOptions) -> NDArray[np.float32]:
    """(k, 4) linear RGBA of the kept points coloured ``"rgb"`` or ``"flat"``."""
    out = np.empty((keep.size, 4), np.float32)
    if mode == "rgb":
        out[:, 3] = options.alpha
        out[:, :3] = srgb_to_linear(np.asarray(message.rgb)[keep])
        if message.alpha is not None:
            out[:, 3] *= np.asarray(message.alpha)[keep]
    else:
        out[:] = options.flat_rgba(FLAT_GREY)
    return out


def scale_name(mode: str, options: DisplayOptions) -> tuple[str, str]:
    """(field, unit) of a colour-mapped mode, as a legend names it."""
    if mode == "intensity":
        return "intensity", ""
    if mode == "range":
        return "range", "m"
    return ("height" if options.axis == "z" else options.axis), "m"


def map_colors(values: dict[int, tuple[str, NDArray[np.float32]]], options: DisplayOptions
               ) -> tuple[dict[int, NDArray[np.float32]], tuple[ColorScale, ...]]:
    """Colour the kept messages' values (position -> (mode, values)) with one range per mode over the topic;
    returns position -> (k, 4) linear RGBA, and the scale of each mode (in the order first met)."""
    modes = list(dict.fromkeys(mode for mode, _ in values.values()))
    colors: dict[int, NDArray[np.float32]] = {}
    scales = []
    for mode in modes:
        mine = {p: v for p, (m, v) in values.items() if m == mode}
        data_low, data_high = value_range(np.concatenate(list(mine.values())), options.color_percentiles)
        low, high = options.color_range if options.color_range is not None else (data_low, data_high)
        field, unit = scale_name(mode, options)
        scales.append(ColorScale(field, unit, float(low), float(high), options.color_map, data_low, data_high))
        for position, v in mine.items():
            out = np.empty((v.size, 4), np.float32)
            out[:, :3] = color_map_linear(options.color_map, normalise(v, low, high))
            out[:, 3] = options.alpha
            colors[position] = out
    return colors, tuple(scales)


def plan_points(topic: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """One topic of point clouds or laser scans -> a ``"points"`` track (see the module docstring)."""
    options = context.options.for_topic(topic.topic)
    counts = DisplayCounts(messages=len(topic.messages))
    shown = context.shown_messages(topic.log_times_ns, options.decay_s, options.time_stride_s)
    stride = 1
    kept: dict[int, NDArray[np.float32]] = {}  # position in ``shown`` -> points
    direct: dict[int, NDArray[np.float32]] = {}  # position -> colours of rgb or flat points
    mapped: dict[int, tuple[str, NDArray[np.float32]]] = {}  # position -> (mode, values) of colour-mapped points
    total = 0
    unresolved: set[str] = set()
    warn: set[str] = set()
    for chunk_start in range(0, shown.size, _CHUNK):
        positions = [p for p in range(chunk_start, min(chunk_start + _CHUNK, shown.size)) if p % stride == 0]
        messages = [topic.messages[int(shown[p])] for p in positions]  # a thinned-out message is never read
        if topic.msgtype == MULTI_ECHO_LASER_SCAN_TYPE:
            messages = [select_echoes(m, options.echo) for m in messages]
        T = context.message_transforms(messages, topic.log_times_ns[shown[positions]])
        for position, message, T_world in zip(positions, messages, T, strict=True):
            if position % stride:
                continue
            counts.points_in += len(message.points)
            if not np.isfinite(T_world).all():
                counts.skipped_unresolved += 1
                unresolved.add(message.frame_id)
                continue
            local = np.asarray(message.points, dtype=np.float64)
            world = local @ T_world[:3, :3].T + T_world[:3, 3]
            keep = decimate(world, options.voxel_size_m, options.max_points_per_message)
            world = world[keep]
            kept[position] = world.astype(np.float32)
            mode = color_field(message, keep, options, warn)
            if mode in ("rgb", "flat"):
                direct[position] = direct_colors(message, mode, keep, options)
            else:
                mapped[position] = (mode, field_values(message, mode, local[keep], world, keep, options))
            total += keep.size
            while total > options.max_points_per_topic and len(kept) > 1:
                projected = total * shown.size / (position + 1)
                stride *= max(2, math.ceil(projected / (_BUDGET_FILL * options.max_points_per_topic)))
                kept = {p: a for p, a in kept.items() if p % stride == 0}
                direct = {p: a for p, a in direct.items() if p % stride == 0}
                mapped = {p: a for p, a in mapped.items() if p % stride == 0}
                total = sum(a.shape[0] for a in kept.values())
    colored, scales = map_colors(mapped, options)
    colored.update(direct)
    order = sorted(kept)
    log_times = topic.log_times_ns[shown[order]] if order else np.zeros(0, np.int64)
    first, stop = context.spans(log_times, options.decay_s)
    start_frame, end_frame = context.blender_frames(first, stop)
    geometry = PointSet(
        points=np.concatenate([kept[p] for p in order]) if order else np.zeros((0, 3), np.float32),
        colors=np.concatenate([colored[p] for p in order]) if order else np.zeros((0, 4), np.float32),
        counts=np.array([kept[p].shape[0] for p in order], dtype=np.int64),
        start_frame=start_frame, end_frame=end_frame, log_times_ns=log_times, radius_m=options.point_diameter_m / 2,
        color_scales=scales)
    counts.kept = len(order)
    counts.points_kept = int(geometry.counts.sum())
    counts.skipped_stride = counts.messages - counts.kept - counts.skipped_unresolved
    problems = [f"{topic.topic}: {w}" for w in sorted(warn)]
    report_unresolved(problems, topic.topic, unresolved, context.fixed_frame, counts.skipped_unresolved)
    if stride > 1:
        problems.append(f"{topic.topic}: more points than max_points_per_topic={options.max_points_per_topic}; "
                        f"only every {stride}th shown message is kept ({counts.points_kept} points). Raise it, or "
                        "lower max_points_per_message / set voxel_size_m to keep more messages")
    return DisplayTrack(topic.topic, topic.msgtype, POINTS_KIND, geometry, counts, problems)


PLANNERS = {POINT_CLOUD2_TYPE: plan_points, LASER_SCAN_TYPE: plan_points, MULTI_ECHO_LASER_SCAN_TYPE: plan_points}
