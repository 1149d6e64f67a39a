"""Point displays (pure): ``sensor_msgs/PointCloud2`` and ``sensor_msgs/LaserScan`` into one :class:`PointSet` per
topic, every kept point in world coordinates with its colour and the frames its message is shown on.

Colouring follows RViz's colour transformers:

- ``rgb``: the cloud's packed ``rgb``/``rgba`` bytes (sRGB, converted to linear for Blender), alpha from ``rgba``.
- ``intensity`` / ``axis``: the value (the ``intensity`` field, or the fixed-frame x, y or z) is normalised with
  ``v = (value - min) / (max - min)`` (clipped to 0..1; min and max given, or each message's own over its kept
  points) and mapped through :func:`rainbow`, RViz's default ramp: red at the minimum through yellow, green, cyan
  and blue to magenta at the maximum.
- ``flat``: one colour (``DisplayOptions.flat_color``, white by default).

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

from apollo_blender_core.planning.displays.model import (
    DisplayContext,
    DisplayCounts,
    DisplayMessages,
    DisplayOptions,
    DisplayTrack,
    report_unresolved,
)
from apollo_blender_core.planning.markers.model import srgb_to_linear
from apollo_blender_core.session.decode.laserscan import LASER_SCAN_TYPE
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE

POINTS_KIND = "points"
_RAINBOW = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1]], dtype=np.float64)
_RAINBOW_AT = np.linspace(0.0, 1.0, len(_RAINBOW))
_RAMP_STEPS = 5 * 4096 + 1  # the tabulated linear rainbow: its corners (every 0.2) on steps, within 3e-4 between
_CHUNK = 64  # messages posed with one TF lookup per frame
_BUDGET_FILL = 0.9  # a thinning aims at this share of the points budget, leaving room for larger messages
WHITE = (1.0, 1.0, 1.0)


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
    """

    points: NDArray[np.float32]
    colors: NDArray[np.float32]
    counts: NDArray[np.int64]
    start_frame: NDArray[np.int32]
    end_frame: NDArray[np.int32]
    log_times_ns: NDArray[np.int64]
    radius_m: float

    def point_frames(self) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """(N,) start and end frame of every point (its message's)."""
        return np.repeat(self.start_frame, self.counts), np.repeat(self.end_frame, self.counts)


def rainbow(values: Any) -> NDArray[np.float64]:
    """(n,) values in 0..1 (clipped) -> (n, 3) sRGB colours: piecewise linear through red (0), yellow (0.2),
    green (0.4), cyan (0.6), blue (0.8) and magenta (1)."""
    v = np.clip(np.asarray(values, dtype=np.float64).reshape(-1), 0.0, 1.0)
    return np.stack([np.interp(v, _RAINBOW_AT, _RAINBOW[:, c]) for c in range(3)], axis=-1)


def _tabulated_rainbow() -> NDArray[np.float32]:
    return srgb_to_linear(rainbow(np.linspace(0.0, 1.0, _RAMP_STEPS)))


_RAINBOW_LINEAR = _tabulated_rainbow()


def linear_rainbow(values: NDArray[np.float64]) -> NDArray[np.float32]:
    """(n,) values in 0..1 (clipped) -> (n, 3) linear colours of :func:`rainbow`, read from a table of
    ``_RAMP_STEPS`` steps (within 3e-4 of converting the exact ramp, far below one 8-bit step); NaN gives red."""
    steps = np.fmin(np.fmax(values * (_RAMP_STEPS - 1) + 0.5, 0), _RAMP_STEPS - 1).astype(np.intp)  # NaN: red
    return _RAINBOW_LINEAR[steps]


def normalise(values: NDArray[Any], value_range: tuple[float, float] | None) -> NDArray[np.float64]:
    """``(values - min) / (max - min)``; min/max given or the values' own; 0 where the range is empty."""
    v = np.asarray(values, dtype=np.float64)
    lo, hi = value_range if value_range is not None else ((float(v.min()), float(v.max())) if v.size else (0, 0))
    span = float(hi) - float(lo)
    out: NDArray[np.float64] = (v - lo) / span if span > 0 else np.zeros_like(v)
    return out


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


def point_colors(message: Any, world: NDArray[np.float64], keep: NDArray[np.int64], options: DisplayOptions,
                 warn: set[str]) -> NDArray[np.float32]:
    """(k, 4) linear RGBA of the kept points of ``message`` (``world``: those points in the fixed frame)."""
    rgb, alpha, intensity = (getattr(message, name, None) for name in ("rgb", "alpha", "intensity"))
    mode = options.color_mode
    if mode == "auto":
        mode = "rgb" if rgb is not None else "intensity" if intensity is not None else "flat"
    elif (mode == "rgb" and rgb is None) or (mode == "intensity" and intensity is None):
        warn.add(f"color_mode {mode!r} but the messages have no {mode} field: drawn flat")
        mode = "flat"
    out = np.empty((keep.size, 4), np.float32)
    out[:, 3] = options.alpha
    if mode == "rgb":
        out[:, :3] = srgb_to_linear(np.asarray(rgb)[keep])
        if alpha is not None:
            out[:, 3] *= np.asarray(alpha)[keep]
    elif mode == "intensity":
        out[:, :3] = linear_rainbow(normalise(np.asarray(intensity)[keep], options.intensity_range))
    elif mode == "axis":
        column = world[:, "xyz".index(options.axis)]
        out[:, :3] = linear_rainbow(normalise(column, options.axis_range))
    else:
        out[:, :3] = srgb_to_linear(options.flat_color or WHITE)
    return out


def plan_points(topic: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """One topic of point clouds or laser scans -> a ``"points"`` track (see the module docstring)."""
    options = context.options.for_topic(topic.topic)
    counts = DisplayCounts(messages=len(topic.messages))
    shown = context.shown_messages(topic.log_times_ns, options.decay_s, options.time_stride_s)
    stride = 1
    kept: dict[int, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}  # position in ``shown`` -> arrays
    total = 0
    unresolved: set[str] = set()
    warn: set[str] = set()
    for chunk_start in range(0, shown.size, _CHUNK):
        positions = [p for p in range(chunk_start, min(chunk_start + _CHUNK, shown.size)) if p % stride == 0]
        messages = [topic.messages[int(shown[p])] for p in positions]  # a thinned-out message is never read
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
            kept[position] = (world.astype(np.float32), point_colors(message, world, keep, options, warn))
            total += keep.size
            while total > options.max_points_per_topic and len(kept) > 1:
                projected = total * shown.size / (position + 1)
                stride *= max(2, math.ceil(projected / (_BUDGET_FILL * options.max_points_per_topic)))
                kept = {p: arrays for p, arrays in kept.items() if p % stride == 0}
                total = sum(a[0].shape[0] for a in kept.values())
    order = sorted(kept)
    log_times = topic.log_times_ns[shown[order]] if order else np.zeros(0, np.int64)
    first, stop = context.spans(log_times, options.decay_s)
    start_frame, end_frame = context.blender_frames(first, stop)
    arrays = [kept[p] for p in order]
    geometry = PointSet(
        points=np.concatenate([a[0] for a in arrays]) if arrays else np.zeros((0, 3), np.float32),
        colors=np.concatenate([a[1] for a in arrays]) if arrays else np.zeros((0, 4), np.float32),
        counts=np.array([a[0].shape[0] for a in arrays], dtype=np.int64),
        start_frame=start_frame, end_frame=end_frame, log_times_ns=log_times, radius_m=options.point_size_m / 2)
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


PLANNERS = {POINT_CLOUD2_TYPE: plan_points, LASER_SCAN_TYPE: plan_points}
