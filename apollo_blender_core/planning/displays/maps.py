"""``nav_msgs/OccupancyGrid`` (maps and costmaps) -> textured planes, one per map version (pure).

A map is a plane ``width * resolution`` by ``height * resolution`` metres whose corner ``(0, 0)`` is ``info.origin``
in the header frame, posed with TF at its header stamp. Its texture has one pixel per cell, row 0 of the texture
being row 0 of the grid (the origin's row; Blender images also start at the bottom row), so texture coordinate
``(u, v)`` in 0..1 is the point ``(u * width, v * height) * resolution`` of the origin's frame.

A new message replaces the one before (RViz's map display keeps only the latest). Versions: consecutive messages
with the same cells and pose are one version, and at most ``max_versions`` versions (and
:data:`MAX_TEXTURE_PIXELS` cells in all) are kept, picked evenly through the replay; each kept version is shown
until the next kept one.

Colours, RViz's palettes (``rviz_default_plugins`` palette builder) indexed by the cell value as a byte
(-1 -> 255), as sRGB bytes:

- ``map``: 0..100 grey ``255 - 255 * v // 100`` (0 free white, 100 occupied black); -1 unknown (0x70, 0x89, 0x86);
  101..127 green; -128..-2 red to yellow. Opaque: RViz draws this scheme without the palette's alpha, blended by
  the display's Alpha (``alpha`` here, default 1; RViz's default is 0.7).
- ``costmap``: 0 fully transparent; 1..98 blue to red (``r = 255 * v // 100``, ``b = 255 - r``); 99 (inscribed)
  cyan; 100 (lethal) magenta; -1 and illegal values as in ``map``. The palette's alpha is multiplied by ``alpha``.
- ``raw``: the byte value as grey, opaque.
- ``auto`` (default): ``costmap`` when the topic name contains "costmap", else ``map``.

Differences from RViz: the binary threshold option is not offered; the plane is drawn unlit (an emission shader)
and cells stay crisp (closest-pixel lookup), where RViz may filter at grazing angles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays.model import (
    DisplayContext,
    DisplayCounts,
    DisplayTrack,
    PlanDisplay,
    report_unresolved,
)
from apollo_blender_core.session.display_reading import DisplayMessages

MAP_KIND = "map"
OCCUPANCY_GRID_TYPE = "nav_msgs/msg/OccupancyGrid"
COLOR_SCHEMES = ("auto", "map", "costmap", "raw")
MAX_TEXTURE_PIXELS = 64_000_000
"""Cells kept over all versions of one map topic (256 MB of RGBA bytes in Blender)."""
UNKNOWN_RGB = (0x70, 0x89, 0x86)


def _illegal_and_unknown(palette: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Fill the palette rows shared by every RViz scheme: 101..127 green, 128..254 red to yellow, 255 (-1)."""
    palette[101:128] = (0, 255, 0, 255)
    palette[128:255, 0] = 255
    palette[128:255, 1] = (255 * (np.arange(128, 255) - 128)) // (254 - 128)
    palette[128:255, 2] = 0
    palette[128:255, 3] = 255
    palette[255] = (*UNKNOWN_RGB, 255)
    return palette


def map_palette() -> NDArray[np.uint8]:
    """(256, 4) sRGB bytes of RViz's "map" scheme, by cell value as a byte."""
    palette = np.zeros((256, 4), np.uint8)
    grey = 255 - (255 * np.arange(101)) // 100
    palette[:101, :3] = grey[:, None]
    palette[:101, 3] = 255
    return _illegal_and_unknown(palette)


def costmap_palette() -> NDArray[np.uint8]:
    """(256, 4) sRGB bytes of RViz's "costmap" scheme (value 0 transparent)."""
    palette = np.zeros((256, 4), np.uint8)
    red = (255 * np.arange(1, 99)) // 100
    palette[1:99, 0] = red
    palette[1:99, 2] = 255 - red
    palette[1:99, 3] = 255
    palette[99] = (0, 255, 255, 255)
    palette[100] = (255, 0, 255, 255)
    return _illegal_and_unknown(palette)


def raw_palette() -> NDArray[np.uint8]:
    """(256, 4): the byte value as an opaque grey."""
    palette = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 4, axis=1)
    palette[:, 3] = 255
    return palette


def resolve_scheme(scheme: str, topic: str) -> str:
    """The colour scheme a topic is drawn in (``auto`` -> ``costmap`` for topics naming a costmap)."""
    if scheme not in COLOR_SCHEMES:
        raise ReplayError(f"map color scheme {scheme!r}: use one of {', '.join(COLOR_SCHEMES)}")
    if scheme == "auto":
        return "costmap" if "costmap" in topic.lower() else "map"
    return scheme


def cell_colors(cells: NDArray[np.int8], scheme: str, alpha: float = 1.0) -> NDArray[np.uint8]:
    """(height, width, 4) sRGB bytes of the cells (``map``, ``costmap`` or ``raw``), alpha scaled by ``alpha``."""
    palettes = {"map": map_palette, "costmap": costmap_palette, "raw": raw_palette}
    if scheme not in palettes:
        raise ReplayError(f"map color scheme {scheme!r}: use one of {', '.join(palettes)}")
    palette = palettes[scheme]()
    palette[:, 3] = np.round(palette[:, 3] * float(alpha)).astype(np.uint8)
    rgba: NDArray[np.uint8] = palette[np.asarray(cells).astype(np.uint8)]
    return rgba


@dataclass(frozen=True)
class TexturedPlane:
    """One picture on a quad, shown on ``start_frame <= f < end_frame`` (a map version, a camera image).

    Attributes:
        corners_world: (4, 3) corners in the fixed frame for the texture coordinates (0,0), (1,0), (1,1), (0,1).
        rgba: (rows, columns, 4) uint8 sRGB texture, row 0 at texture coordinate v = 0 (the bottom, as Blender
            stores images).
    """

    corners_world: NDArray[np.float64]
    rgba: NDArray[np.uint8]
    start_frame: int
    end_frame: int


def grid_corners(T_world_origin: NDArray[np.float64], size_m: tuple[float, float]) -> NDArray[np.float64]:
    """(4, 3) corners of a ``size_m = (width, height)`` map whose cell (0, 0) corner is at ``T_world_origin``:
    origin, +x, +x+y, +y."""
    w, h = size_m
    local = np.array([[0, 0, 0, 1], [w, 0, 0, 1], [w, h, 0, 1], [0, h, 0, 1]], dtype=np.float64)
    corners: NDArray[np.float64] = (local @ np.asarray(T_world_origin).T)[:, :3]
    return corners


@dataclass(frozen=True)
class MapGeometry:
    """The map versions of one topic, in frame order, and the colour scheme they were drawn in."""

    versions: tuple[TexturedPlane, ...]
    scheme: str


def evenly_picked(n: int, k: int) -> NDArray[np.int64]:
    """Indices of ``k`` of ``n`` items picked evenly, first and last included (all ``n`` when ``n <= k``)."""
    if n <= k:
        return np.arange(n, dtype=np.int64)
    picked: NDArray[np.int64] = np.unique(np.round(np.linspace(0, n - 1, max(k, 1))).astype(np.int64))
    return picked


def keep_versions(first: NDArray[np.int64], stop: NDArray[np.int64], same_as_previous: NDArray[np.bool_],
                  limit: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The replacement rule of versioned displays (maps, camera images, planned trajectories).

    Args:
        first, stop: (n,) frame indices each message is shown on (``first <= i < stop``), in log-time order, each
            message shown until the next one.
        same_as_previous: (n,) True where a message looks exactly like the one before (it only extends it).
        limit: at most this many versions (>= 1), picked evenly; each kept one is shown until the next kept one.

    Returns:
        (index of the message each version shows, its first frame index, its stop frame index), each (v,).
    """
    n = int(first.size)
    if n == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty
    starts = np.flatnonzero(~np.asarray(same_as_previous, dtype=bool) | (np.arange(n) == 0))
    starts = starts[evenly_picked(int(starts.size), int(limit))]
    version_first = first[starts]
    version_stop = np.append(version_first[1:], stop[-1])
    return starts.astype(np.int64), version_first.astype(np.int64), version_stop.astype(np.int64)


def plan_occupancy_grids(messages: DisplayMessages, context: DisplayContext, *, scheme: str = "auto",
                         max_versions: int = 16) -> DisplayTrack:
    """One topic of OccupancyGrid messages (``session.decode.occupancy.OccupancyGrid``) -> a ``map`` track."""
    options = context.options.for_topic(messages.topic)
    resolved = resolve_scheme(scheme, messages.topic)
    if int(max_versions) < 1:
        raise ReplayError(f"map max_versions={max_versions!r}: must be >= 1")
    counts = DisplayCounts(messages=len(messages.messages))
    problems: list[str] = []
    shown = context.shown_messages(messages.log_times_ns, 0.0, options.time_stride_s)
    counts.skipped_stride = counts.messages - int(shown.size)
    grids: list[Any] = [messages.messages[i] for i in shown]
    T = context.message_transforms(grids, messages.log_times_ns[shown]) if grids else np.zeros((0, 4, 4))
    resolved_rows = np.isfinite(T).all(axis=(1, 2))
    counts.skipped_unresolved = int((~resolved_rows).sum())
    report_unresolved(problems, messages.topic, {grids[i].frame_id for i in np.flatnonzero(~resolved_rows)},
                      context.fixed_frame, counts.skipped_unresolved)
    grids = [g for g, ok in zip(grids, resolved_rows, strict=True) if ok]
    T_world_origin = np.array([T_frame @ g.T_frame_origin for T_frame, g in
                               zip(T[resolved_rows], grids, strict=True)]).reshape(-1, 4, 4)
    first, stop = context.spans(messages.log_times_ns[shown][resolved_rows])
    same = np.array([i > 0 and _same_map(grids[i - 1], grids[i], T_world_origin[i - 1], T_world_origin[i])
                     for i in range(len(grids))], dtype=bool)
    largest = max((g.width * g.height for g in grids), default=1)
    limit = min(int(max_versions), max(1, MAX_TEXTURE_PIXELS // max(largest, 1)))
    picked, version_first, version_stop = keep_versions(first, stop, same, limit)
    distinct = int((~same).sum()) if same.size else 0
    if picked.size < distinct:
        problems.append(f"{messages.topic}: {distinct} different maps; {picked.size} of them (evenly through the "
                        "replay) are shown, each until the next one shown")
    starts, ends = context.blender_frames(version_first, version_stop)
    versions = tuple(
        TexturedPlane(grid_corners(T_world_origin[i], (grids[i].width * grids[i].resolution,
                                                       grids[i].height * grids[i].resolution)),
                      cell_colors(grids[i].data, resolved, options.alpha), int(s), int(e))
        for i, s, e in zip(picked, starts, ends, strict=True))
    counts.kept = len(versions)
    counts.points_in = sum(g.width * g.height for g in grids)
    counts.points_kept = sum(v.rgba.shape[0] * v.rgba.shape[1] for v in versions)
    return DisplayTrack(messages.topic, messages.msgtype, MAP_KIND, MapGeometry(versions, resolved), counts, problems)


def _same_map(a: Any, b: Any, T_a: NDArray[np.float64], T_b: NDArray[np.float64]) -> bool:
    return bool(a.width == b.width and a.height == b.height and a.resolution == b.resolution
                and np.allclose(T_a, T_b, rtol=0.0, atol=1e-9) and np.array_equal(a.data, b.data))


def plan_map_topic(messages: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """The registered planner: :func:`plan_occupancy_grids` with the options' scheme and version bound."""
    options = context.options.for_topic(messages.topic)
    return plan_occupancy_grids(messages, context, scheme=options.map_color_scheme,
                                max_versions=options.max_versions)


PLANNERS: dict[str, PlanDisplay] = {OCCUPANCY_GRID_TYPE: plan_map_topic}

