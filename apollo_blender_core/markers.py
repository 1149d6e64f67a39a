"""Marker timelines with RViz semantics, planned onto replay frames (pure: numpy only).

A marker is identified by ``(topic, ns, id)``. ADD/MODIFY replaces the whole marker and restarts its lifetime,
DELETE removes one, DELETEALL removes every marker of the topic (or only of ``ns`` when set). Lifetimes count from
the message's log time. ``frame_locked`` markers follow their frame at every frame; the others are placed once with
the transform at their stamp (stamp 0: the log time, RViz's "latest").

Every marker version is expanded into one of a few primitive *kinds* expressed in the marker's own pose frame:

================  ==================================================================================
kind              geometry of one version
================  ==================================================================================
``cubes``         ``points`` are cube centres; per-frame ``scale`` = edge lengths (CUBE, CUBE_LIST, POINTS)
``spheres``       ``points`` are centres; ``scale`` = diameters (SPHERE, SPHERE_LIST)
``cylinders``     ``points`` are centres; ``scale`` = x/y diameters, z height (CYLINDER)
``lines``         ``points`` + ``edges`` (m, 2); ``scale[0]`` = line width (LINE_STRIP, LINE_LIST)
``triangles``     ``points`` (scaled) + ``faces`` (k, 3) (TRIANGLE_LIST, ARROW as a generated mesh)
``text``          ``text``; ``scale[2]`` = text height (TEXT_VIEW_FACING)
``mesh``          ``mesh_resource``; ``scale`` per axis (MESH_RESOURCE)
================  ==================================================================================

Identical geometry is stored once per track: a marker republished unchanged at 30 Hz costs one geometry, and a
version that is never alive at any frame costs nothing. The Blender layer turns each track into a handful of
objects whose transform, scale, colour and "which geometry" are keyed only where they change.
"""

from __future__ import annotations

import hashlib
from array import array
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.session.markers_cdr import paused_gc
from apollo_blender_core.transforms import unit_quaternion_to_matrix

# visualization_msgs/Marker type and action values
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, CUBE_LIST, SPHERE_LIST, POINTS = range(9)
TEXT_VIEW_FACING, MESH_RESOURCE, TRIANGLE_LIST = 9, 10, 11
ADD, MODIFY_DEPRECATED, DELETE, DELETEALL = 0, 1, 2, 3

TYPE_NAMES = {
    ARROW: "ARROW", CUBE: "CUBE", SPHERE: "SPHERE", CYLINDER: "CYLINDER", LINE_STRIP: "LINE_STRIP",
    LINE_LIST: "LINE_LIST", CUBE_LIST: "CUBE_LIST", SPHERE_LIST: "SPHERE_LIST", POINTS: "POINTS",
    TEXT_VIEW_FACING: "TEXT_VIEW_FACING", MESH_RESOURCE: "MESH_RESOURCE", TRIANGLE_LIST: "TRIANGLE_LIST",
}

Kind = Literal["cubes", "spheres", "cylinders", "lines", "triangles", "text", "mesh"]
KIND_OF_TYPE: dict[int, Kind] = {
    ARROW: "triangles", CUBE: "cubes", SPHERE: "spheres", CYLINDER: "cylinders", LINE_STRIP: "lines",
    LINE_LIST: "lines", CUBE_LIST: "cubes", SPHERE_LIST: "spheres", POINTS: "cubes", TEXT_VIEW_FACING: "text",
    MESH_RESOURCE: "mesh", TRIANGLE_LIST: "triangles",
}

DEFAULT_MAX_POINTS = 200_000
FloatArray = NDArray[np.float64]


class MarkerLike(Protocol):
    """What the planner reads from a marker (``apollo_blender_core.session.Marker`` has all of it)."""

    frame_id: str
    stamp_ns: int
    ns: str
    id: int
    type: int
    action: int
    position: Any
    orientation: Any
    scale: Any
    color: Any
    lifetime_ns: int
    frame_locked: bool
    points: Any
    colors: Any
    text: str
    mesh_resource: str


class MarkerEventLike(Protocol):
    """A marker with the log time and topic it arrived on (``apollo_blender_core.session.MarkerEvent``)."""

    log_time_ns: int
    topic: str
    marker: Any


# lookup_many(target_frame, source_frame, stamps_ns (T,)) -> (T, 4, 4) T_target_source, NaN or None where unknown
TransformLookup = Callable[[str, str, NDArray[np.int64]], "FloatArray | None"]


def srgb_to_linear(srgb: Any) -> NDArray[np.float32]:
    """sRGB-encoded colours (..., 3 or 4) in [0, 1] to linear RGB; alpha (if any) is kept as is."""
    rgba = np.clip(np.asarray(srgb, dtype=np.float64), 0.0, 1.0)
    out = rgba.copy()
    rgb = rgba[..., :3]
    out[..., :3] = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return out.astype(np.float32)


def pose_matrix(position: Any, orientation_xyzw: Any) -> FloatArray:
    """(4, 4) transform from a position (3,) and a quaternion (x, y, z, w); a zero quaternion means identity."""
    x, y, z, w = (float(v) for v in np.asarray(orientation_xyzw, dtype=np.float64).reshape(4))
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    T = np.eye(4)
    if norm > 1e-12 and np.isfinite(norm):
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        T[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    T[:3, 3] = np.asarray(position, dtype=np.float64).reshape(3)
    return T


def pose_matrices(positions: Any, orientations_xyzw: Any) -> FloatArray:
    """(K, 4, 4) transforms from positions (K, 3) and quaternions (K, 4) xyzw, as :func:`pose_matrix` row by row
    (a zero or non-finite quaternion means identity)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(orientations_xyzw, dtype=np.float64).reshape(-1, 4)
    norm = np.sqrt(np.sum(q * q, axis=1))
    ok = (norm > 1e-12) & np.isfinite(norm)
    q = np.where(ok[:, None], q / np.where(ok, norm, 1.0)[:, None], np.array([0.0, 0.0, 0.0, 1.0]))
    T = np.zeros((p.shape[0], 4, 4))
    T[:, :3, :3] = unit_quaternion_to_matrix(q)
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T


@dataclass(slots=True)
class MarkerGeometry:
    """One distinct geometry of a track, in the marker's pose frame (metres).

    ``points`` (n, 3); ``edges`` (m, 2) int32 for lines; ``faces`` (k, 3) int32 for triangles; ``colors`` (n, 4)
    float32 linear RGBA per point, or None when the whole version has the track's per-frame colour.
    """

    points: FloatArray
    edges: NDArray[np.int32] | None = None
    faces: NDArray[np.int32] | None = None
    colors: NDArray[np.float32] | None = None
    text: str = ""
    mesh_resource: str = ""
    mesh_use_embedded_materials: bool = False


@dataclass
class MarkerTrack:
    """One marker identity's primitives of one kind, sampled on the replay frames (F = number of frames).

    ``geometry_index`` (F,) int32 indexes ``geometries`` (-1: not alive at that frame); ``T_fixed_marker``
    (F, 4, 4) the marker pose in the fixed frame (identity where not alive); ``scale`` (F, 3) the marker scale;
    ``color`` (F, 4) float32 linear RGBA (white where per-point colours hold the colour).
    """

    topic: str
    ns: str
    marker_id: int
    kind: Kind
    collection_name: str
    geometries: list[MarkerGeometry]
    geometry_index: NDArray[np.int32]
    T_fixed_marker: FloatArray
    scale: FloatArray
    color: NDArray[np.float32]

    @property
    def alive(self) -> NDArray[np.bool_]:
        """(F,) True where the marker is alive."""
        return self.geometry_index >= 0

    def visible_spans(self) -> NDArray[np.int64]:
        """(k, 2) ``[first, last]`` frame indices (inclusive, 0-based) of every run of frames where it is alive."""
        return runs_of_true(self.alive)


@dataclass
class MarkerTimeline:
    """Every marker track of a replay, plus what went wrong (each problem reported once)."""

    frame_stamps_ns: NDArray[np.int64]
    fixed_frame: str
    tracks: list[MarkerTrack] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    num_events: int = 0

    def identities(self) -> dict[str, list[MarkerTrack]]:
        """Tracks grouped by collection name (one collection per marker identity)."""
        grouped: dict[str, list[MarkerTrack]] = {}
        for track in self.tracks:
            grouped.setdefault(track.collection_name, []).append(track)
        return grouped

    def track(self, ns: str, marker_id: int, *, topic: str | None = None, kind: Kind | None = None) -> MarkerTrack:
        """The track of one identity; raises ReplayError naming the ones that exist when there is none."""
        for t in self.tracks:
            same = t.ns == ns and t.marker_id == marker_id and (topic is None or t.topic == topic)
            if same and (kind is None or t.kind == kind):
                return t
        known = ", ".join(sorted({f"{t.topic}:{t.ns}/{t.marker_id}" for t in self.tracks})) or "none"
        raise ReplayError(f"no marker track {ns!r}/{marker_id} (topic {topic}); known: {known}")


def runs_of_true(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """(k, 2) inclusive ``[first, last]`` index pairs of the runs of True in a 1-D boolean array."""
    m = np.asarray(mask, dtype=bool).astype(np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    spans: NDArray[np.int64] = np.stack([starts, ends], axis=1).astype(np.int64)
    return spans


# ----------------------------------------------------------------------------------------------------------------
# building the timeline


@dataclass(slots=True)
class _Version:
    """One alive interval of one marker message: [start_ns, end_ns) on the log-time timeline."""

    topic: str
    marker: Any
    start_ns: int
    end_ns: int


@dataclass
class _TrackBuilder:
    topic: str
    ns: str
    marker_id: int
    kind: Kind
    geometries: list[MarkerGeometry] = field(default_factory=list)
    geometry_keys: dict[bytes, int] = field(default_factory=dict)
    # one row per ended version, in compact columns (no Python object per version): alive [start, end) log time,
    # geometry index, look index, TF stamp (header stamp or log time)
    starts: array[int] = field(default_factory=lambda: array("q"))
    ends: array[int] = field(default_factory=lambda: array("q"))
    geometry: array[int] = field(default_factory=lambda: array("q"))
    look: array[int] = field(default_factory=lambda: array("q"))
    stamps: array[int] = field(default_factory=lambda: array("q"))
    # distinct (frame_id, frame_locked, position, orientation, scale, sRGB colour or None for per-point colours)
    looks: list[_Look] = field(default_factory=list)
    look_keys: dict[Any, int] = field(default_factory=dict)


class _Reporter:
    """Collects problems, each distinct message once."""

    def __init__(self) -> None:
        self.messages: list[str] = []
        self._seen: set[str] = set()

    def once(self, key: str, message: str) -> None:
        if key not in self._seen:
            self._seen.add(key)
            self.messages.append(message)


def build_marker_timeline(
    events: Iterable[MarkerEventLike],
    frame_stamps_ns: Any,
    *,
    fixed_frame: str,
    lookup_many: TransformLookup | None = None,
    max_points: int = DEFAULT_MAX_POINTS,
) -> MarkerTimeline:
    """Plan every marker onto the replay frames.

    Args:
        events: marker events in any order (sorted here by log time, stable).
        frame_stamps_ns: (F,) int64 source log time of every replay frame, non-decreasing.
        fixed_frame: the frame the scene is expressed in; markers in that frame (or with an empty frame_id) need
            no TF.
        lookup_many: TF lookups ``(target, source, stamps_ns) -> (T, 4, 4)``; None when the session has no TF.
        max_points: a marker with more points is thinned to this many (every k-th point) with a warning.

    Returns:
        The timeline; ``problems`` lists unknown frames, unknown types and actions, thinned markers (once each).
    """
    stamps = _frame_stamps(frame_stamps_ns)
    # millions of small objects (versions, spans) and none in a cycle: the cyclic collector would rescan every
    # marker of the session again and again while they are made
    with paused_gc():
        return _plan_timeline(events, stamps, fixed_frame, lookup_many, max_points)


def _plan_timeline(events: Iterable[MarkerEventLike], stamps: NDArray[np.int64], fixed_frame: str,
                   lookup_many: TransformLookup | None, max_points: int) -> MarkerTimeline:
    builder = MarkerTimelineBuilder(max_points=max_points)
    builder.add(sorted(events, key=lambda e: int(e.log_time_ns)))
    return builder.finish(stamps, fixed_frame=fixed_frame, lookup_many=lookup_many)


def _frame_stamps(frame_stamps_ns: Any) -> NDArray[np.int64]:
    """The replay frames' source stamps as a checked ``(F,)`` int64 array."""
    stamps = np.asarray(frame_stamps_ns, dtype=np.int64).reshape(-1)
    if stamps.size > 1 and np.any(np.diff(stamps) < 0):
        raise ReplayError("frame stamps must be non-decreasing; build them with apollo_blender_core.replay")
    return stamps


def _detached(points: FloatArray) -> FloatArray:
    """``points`` copied when they view a whole message's bytes (which they would keep alive)."""
    base = points.base
    while isinstance(base, np.ndarray):
        base = base.base
    if isinstance(base, (bytes, bytearray, memoryview)):
        return points.copy()
    return points


def _raw(values: Any, dtype: Any) -> bytes:
    """The bytes of a small array (a key): numpy views as they are, anything else converted."""
    return values.tobytes() if type(values) is np.ndarray else np.asarray(values, dtype).tobytes()


class MarkerTimelineBuilder:
    """Builds a :class:`MarkerTimeline` from marker events fed in log-time order (per topic), without keeping the
    messages: each marker version is reduced to its geometry (deduplicated per track) and a few numbers as soon as
    the next message of its identity ends it. So a reader can stream a long session through it and hold only the
    markers alive at once plus the distinct geometries.

    ``add(events)`` any number of times, then ``finish(frame_stamps_ns, fixed_frame=, lookup_many=)`` once.
    ``out_of_order`` tells whether some topic went back in time (the result would then be wrong: sort the events
    and use :func:`build_marker_timeline`).
    """

    def __init__(self, *, max_points: int = DEFAULT_MAX_POINTS) -> None:
        self.max_points = max_points
        self.report = _Reporter()
        self.num_events = 0
        self.out_of_order = False
        #: marker count per header frame (to choose a fixed frame when there is neither TF nor robot)
        self.frame_counts: dict[str, int] = {}
        self._alive: dict[tuple[str, str, int], _Version] = {}
        self._last_ns: dict[str, int] = {}
        self._builders: dict[tuple[str, str, int, Kind], _TrackBuilder] = {}

    def add(self, events: Iterable[MarkerEventLike]) -> None:
        """Apply ADD/DELETE/DELETEALL in the given order (log-time order within each topic)."""
        with paused_gc():
            self._add(events)

    def _add(self, events: Iterable[MarkerEventLike]) -> None:
        alive, last_ns, report, frame_counts = self._alive, self._last_ns, self.report, self.frame_counts
        close = self._close
        count = 0
        for event in events:
            count += 1
            m = event.marker
            t = event.log_time_ns
            topic = event.topic
            if t < last_ns.get(topic, t):
                self.out_of_order = True
            last_ns[topic] = t
            action = m.action
            if action in _ADDS:
                if m.type not in KIND_OF_TYPE:
                    report.once(f"type:{topic}:{int(m.type)}",
                                f"marker {m.ns!r}/{m.id} on {topic}: unknown marker type {int(m.type)}, skipped "
                                f"(known: {', '.join(f'{k}={v}' for k, v in TYPE_NAMES.items())})")
                    continue
                frame_id = m.frame_id
                frame_counts[frame_id] = frame_counts.get(frame_id, 0) + 1
                key = (topic, m.ns, m.id)
                previous = alive.get(key)
                if previous is not None:
                    if previous.end_ns > t:
                        previous.end_ns = t
                    close(previous)
                lifetime = m.lifetime_ns
                alive[key] = _Version(topic, m, t, t + lifetime if lifetime > 0 else _FOREVER_NS)
            elif action == DELETE:
                previous = alive.pop((topic, str(m.ns), int(m.id)), None)
                if previous is not None:
                    previous.end_ns = min(previous.end_ns, t)
                    close(previous)
            elif action == DELETEALL:
                ns = str(m.ns)
                for key in [k for k in alive if k[0] == topic and (not ns or k[1] == ns)]:
                    v = alive.pop(key)
                    v.end_ns = min(v.end_ns, t)
                    close(v)
            else:
                report.once(f"action:{topic}:{action}",
                            f"marker {m.ns!r}/{m.id} on {topic}: unknown action {action}, ignored "
                            "(ADD/MODIFY=0, DELETE=2, DELETEALL=3)")
        self.num_events += count

    def _close(self, version: _Version) -> None:
        """Reduce an ended version to its geometry index and pose numbers (the message is not kept)."""
        if version.end_ns <= version.start_ns:
            return  # replaced at the instant it came: never shown
        m = version.marker
        topic = version.topic
        marker_type = m.type
        kind = KIND_OF_TYPE[marker_type]
        key = (topic, m.ns, m.id, kind)
        builder = self._builders.get(key)
        if builder is None:
            builder = self._builders[key] = _TrackBuilder(topic, str(m.ns), int(m.id), kind)
        points, colors = m.points, m.colors
        per_point_colors = False
        if (marker_type in _POINTS_AS_GIVEN and (colors is None or len(colors) == 0)
                and type(points) is np.ndarray and points.dtype == np.float64 and points.ndim == 2
                and points.shape[0] <= self.max_points):
            # the common case (lines, point lists with one colour): the geometry is the points as they are, so it
            # is hashed before anything is built and only a new one becomes a MarkerGeometry
            g_key = hashlib.blake2b(_TYPE_BYTES[marker_type] + points.tobytes(), digest_size=16).digest()
            index = builder.geometry_keys.get(g_key)
            if index is None:
                index = builder.geometry_keys[g_key] = len(builder.geometries)
                edges = _strip_edges(points.shape[0]) if marker_type == LINE_STRIP else None
                builder.geometries.append(MarkerGeometry(points=_detached(points), edges=edges))
        else:
            geometry = _expand(m, self.report, topic, self.max_points)
            if geometry is None:
                return
            g_key = _geometry_key(geometry, int(marker_type))
            index = builder.geometry_keys.get(g_key)
            if index is None:
                index = builder.geometry_keys[g_key] = len(builder.geometries)
                geometry.points = _detached(geometry.points)
                builder.geometries.append(geometry)
            per_point_colors = geometry.colors is not None
        # the pose, scale and colour are shared by many versions (often all of a track): stored once per track
        position, orientation, scale, color = m.position, m.orientation, m.scale, m.color
        frame_id, locked = m.frame_id, bool(m.frame_locked)
        ndarray = np.ndarray
        if (type(position) is ndarray and type(orientation) is ndarray and type(scale) is ndarray
                and type(color) is ndarray):  # what the session reader gives: no conversion
            raw = position.tobytes() + orientation.tobytes() + scale.tobytes() + color.tobytes()
        else:
            raw = (_raw(position, np.float64) + _raw(orientation, np.float64) + _raw(scale, np.float64)
                   + _raw(color, np.float32))
        look_key = (frame_id, locked, per_point_colors, raw)
        look = builder.look_keys.get(look_key)
        if look is None:
            look = builder.look_keys[look_key] = len(builder.looks)
            builder.looks.append((str(frame_id), locked, position, orientation, scale,
                                  None if per_point_colors else color))
        builder.starts.append(version.start_ns)
        builder.ends.append(min(version.end_ns, _FOREVER_NS))
        builder.geometry.append(index)
        builder.look.append(look)
        builder.stamps.append(m.stamp_ns or version.start_ns)

    def finish(self, frame_stamps_ns: Any, *, fixed_frame: str, lookup_many: TransformLookup | None = None
               ) -> MarkerTimeline:
        """The timeline on the given frames (as :func:`build_marker_timeline`); the builder is spent after."""
        stamps = _frame_stamps(frame_stamps_ns)
        with paused_gc():
            return self._finish(stamps, fixed_frame, lookup_many)

    def _finish(self, stamps: NDArray[np.int64], fixed_frame: str, lookup_many: TransformLookup | None
                ) -> MarkerTimeline:
        for version in sorted(self._alive.values(), key=lambda v: v.start_ns):
            self._close(version)
        self._alive.clear()
        report = self.report
        tf = _TFCache(fixed_frame, lookup_many, report)
        timeline = MarkerTimeline(frame_stamps_ns=stamps, fixed_frame=fixed_frame, num_events=self.num_events)
        names = _collection_names(self._builders.values())
        for builder in self._builders.values():
            if not builder.starts:
                continue
            starts = np.frombuffer(builder.starts, dtype=np.int64)
            ends = np.frombuffer(builder.ends, dtype=np.int64)
            firsts = np.searchsorted(stamps, starts, side="left")
            stops = np.searchsorted(stamps, ends, side="left")
            shown = np.flatnonzero(stops > firsts)  # a version alive only between two frames is never shown
            if not shown.size:
                continue
            spans = _Spans(firsts[shown], stops[shown], np.frombuffer(builder.geometry, dtype=np.int64)[shown],
                           np.frombuffer(builder.look, dtype=np.int64)[shown],
                           np.frombuffer(builder.stamps, dtype=np.int64)[shown])
            builder.starts, builder.ends, builder.geometry, builder.look, builder.stamps = (
                array("q"), array("q"), array("q"), array("q"), array("q"))
            index_f, T_f, scale_f, color_f = _fill_frames(spans, builder, tf, stamps)
            if not np.any(index_f >= 0):
                continue
            geometries, index_f = _drop_unshown(builder.geometries, index_f)
            geometries = _finite_geometries(geometries, report, builder)
            timeline.tracks.append(MarkerTrack(
                topic=builder.topic, ns=builder.ns, marker_id=builder.marker_id, kind=builder.kind,
                collection_name=names[(builder.topic, builder.ns, builder.marker_id)], geometries=geometries,
                geometry_index=index_f, T_fixed_marker=T_f, scale=scale_f, color=color_f))
        self._builders.clear()
        timeline.tracks.sort(key=lambda t: (t.collection_name, t.kind))
        timeline.problems = report.messages
        return timeline


# (frame_id, frame_locked, position (3,), orientation (4,) xyzw, scale (3,), sRGB colour (4,) or None: per-point)
_Look = tuple[str, bool, Any, Any, Any, Any]
_WHITE = np.ones(4, np.float32)


@dataclass
class _Spans:
    """The shown versions of one track (K rows): frame range [first, stop), geometry, look, TF stamp."""

    firsts: NDArray[np.int64]
    stops: NDArray[np.int64]
    geometry: NDArray[np.int64]
    look: NDArray[np.int64]
    stamps: NDArray[np.int64]


def _fill_frames(spans: _Spans, builder: _TrackBuilder, tf: _TFCache, frame_stamps: NDArray[np.int64]
                 ) -> tuple[NDArray[np.int32], FloatArray, FloatArray, NDArray[np.float32]]:
    """Per-frame arrays (F rows) of a track, in bulk: versions placed once are posed with one TF lookup per frame
    and written with one fancy index; frame-locked versions one by one."""
    n = frame_stamps.size
    index_f = np.full(n, -1, np.int32)
    T_f = np.zeros((n, 4, 4))
    T_f[:] = np.eye(4)
    scale_f = np.zeros((n, 3))
    color_f = np.zeros((n, 4), np.float32)
    looks = builder.looks
    T_look = pose_matrices(np.array([lk[2] for lk in looks], dtype=np.float64),
                           np.array([lk[3] for lk in looks], dtype=np.float64))
    scale_look = np.array([lk[4] for lk in looks], dtype=np.float64).reshape(-1, 3)
    srgb = np.array([_WHITE if lk[5] is None else lk[5] for lk in looks], dtype=np.float64).reshape(-1, 4)
    color_look = srgb_to_linear(srgb)
    color_look[[lk[5] is None for lk in looks]] = _WHITE
    fixed_look = np.array([tf.is_fixed(lk[0]) for lk in looks], dtype=bool)
    locked_look = np.array([lk[1] for lk in looks], dtype=bool) & ~fixed_look

    locked = locked_look[spans.look]
    placed = np.flatnonzero(~locked)
    if placed.size:
        look = spans.look[placed]
        T_span = T_look[look]
        keep = np.ones(placed.size, bool)
        # markers in another frame: the transform to the fixed frame at their stamp, one lookup per frame name
        for frame_id in {looks[i][0] for i in np.unique(look[~fixed_look[look]]).tolist()}:
            rows = np.flatnonzero(np.array([looks[i][0] == frame_id for i in range(len(looks))])[look]
                                  & ~fixed_look[look])
            T_frame = tf.placed_transforms(builder.topic, frame_id, spans.stamps[placed[rows]])
            ok = np.isfinite(T_frame).all(axis=(1, 2))
            T_span[rows[ok]] = T_frame[ok] @ T_span[rows[ok]]
            keep[rows[~ok]] = False
        placed, look, T_span = placed[keep], look[keep], T_span[keep]
        firsts, lengths = spans.firsts[placed], spans.stops[placed] - spans.firsts[placed]
        rows_f = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths - firsts, lengths)
        which = np.repeat(np.arange(placed.size), lengths)
        index_f[rows_f] = spans.geometry[placed][which]
        T_f[rows_f] = T_span[which]
        scale_f[rows_f] = scale_look[look][which]
        color_f[rows_f] = color_look[look][which]
    for k in np.flatnonzero(locked).tolist():  # frame-locked: one pose per frame, from TF at every frame
        first, stop, lk = int(spans.firsts[k]), int(spans.stops[k]), int(spans.look[k])
        T_locked = tf.locked_transforms(builder.topic, looks[lk][0], frame_stamps[first:stop])
        if T_locked is None:
            continue
        T = T_locked @ T_look[lk]
        ok = np.isfinite(T).all(axis=(1, 2))
        rows_locked = np.arange(first, stop)[ok]
        index_f[rows_locked] = spans.geometry[k]
        T_f[rows_locked] = T[ok]
        scale_f[rows_locked] = scale_look[lk]
        color_f[rows_locked] = color_look[lk]
    return index_f, T_f, scale_f, color_f


_FOREVER_NS = int(np.iinfo(np.int64).max)
_ADDS = (ADD, MODIFY_DEPRECATED)


class _TFCache:
    """Marker poses in the fixed frame; placed-once lookups and marker poses are cached."""

    def __init__(self, fixed_frame: str, lookup_many: TransformLookup | None, report: _Reporter) -> None:
        self.fixed_frame = fixed_frame
        self.lookup_many = lookup_many
        self.report = report
        self._fixed: dict[str, bool] = {}

    def is_fixed(self, frame_id: str) -> bool:
        fixed = self._fixed.get(frame_id)
        if fixed is None:
            fixed = self._fixed[frame_id] = not frame_id or frame_id.lstrip("/") == self.fixed_frame.lstrip("/")
        return fixed

    def _lookup(self, frame_id: str, stamps: NDArray[np.int64]) -> FloatArray | None:
        if self.lookup_many is None:
            return None
        try:
            result = self.lookup_many(self.fixed_frame, frame_id, stamps)
        except Exception:  # an unknown frame: reported below, not crashed on
            return None
        if result is None:
            return None
        return np.asarray(result, dtype=np.float64).reshape(stamps.size, 4, 4)

    def _report_unknown(self, topic: str, frame_id: str) -> None:
        self.report.once(
            f"frame:{topic}:{frame_id}",
            f"markers on {topic} in frame {frame_id!r}: no transform to the fixed frame {self.fixed_frame!r} "
            "(at some or all times); those markers are hidden there. Record /tf and /tf_static, or pass "
            "--fixed-frame")

    def placed_transforms(self, topic: str, frame_id: str, stamps_ns: NDArray[np.int64]) -> FloatArray:
        """(K, 4, 4) T_fixed_frame at each stamp for markers placed once; NaN (reported) where TF cannot say."""
        unique, inverse = np.unique(stamps_ns, return_inverse=True)
        T = self._lookup(frame_id, unique.astype(np.int64))
        if T is None:
            T = np.full((unique.size, 4, 4), np.nan)
        if not np.isfinite(T).all():
            self._report_unknown(topic, frame_id)
        placed: FloatArray = T[inverse.reshape(-1)]
        return placed

    def locked_transforms(self, topic: str, frame_id: str, stamps_ns: NDArray[np.int64]) -> FloatArray | None:
        """(T, 4, 4) T_fixed_frame at the frame stamps of a frame-locked marker (NaN rows where TF cannot say);
        None (reported) when its frame is unknown."""
        T = self._lookup(frame_id, stamps_ns)
        if T is None or not np.isfinite(T).all():
            self._report_unknown(topic, frame_id)
        return T


# types whose geometry is their points unchanged (when they have one colour and not too many points)
_POINTS_AS_GIVEN = frozenset((LINE_STRIP, CUBE_LIST, SPHERE_LIST, POINTS))
_TYPE_BYTES = {t: t.to_bytes(2, "little") for t in TYPE_NAMES}


def _geometry_key(g: MarkerGeometry, marker_type: int) -> bytes:
    """Content hash of a geometry; edges and faces follow from the type and the point count (the fast path in
    ``_plan_timeline`` hashes the same bytes for points taken as they are)."""
    parts = [_TYPE_BYTES[marker_type], g.points.tobytes()]
    if g.colors is not None:
        parts += [b"c", g.colors.tobytes()]
    if g.text or g.mesh_resource:
        parts.append(g.text.encode() + b"\0" + g.mesh_resource.encode() + bytes([g.mesh_use_embedded_materials]))
    return hashlib.blake2b(b"".join(parts), digest_size=16).digest()


def _finite_geometries(geometries: list[MarkerGeometry], report: _Reporter, builder: _TrackBuilder
                       ) -> list[MarkerGeometry]:
    """Geometries with non-finite points fixed (checked once per track, in bulk): such points are dropped, and
    lines/triangles that used them too."""
    if not geometries or np.isfinite(np.concatenate([g.points for g in geometries])).all():
        return geometries
    fixed: list[MarkerGeometry] = []
    dropped = 0
    for g in geometries:
        finite = np.isfinite(g.points).all(axis=1)
        if finite.all():
            fixed.append(g)
            continue
        dropped += int((~finite).sum())
        remap = np.cumsum(finite) - 1
        edges = None if g.edges is None else remap[g.edges[finite[g.edges].all(axis=1)]].astype(np.int32)
        faces = None if g.faces is None else remap[g.faces[finite[g.faces].all(axis=1)]].astype(np.int32)
        fixed.append(MarkerGeometry(points=g.points[finite], edges=edges, faces=faces,
                                    colors=None if g.colors is None else g.colors[finite], text=g.text,
                                    mesh_resource=g.mesh_resource,
                                    mesh_use_embedded_materials=g.mesh_use_embedded_materials))
    report.once(f"nan:{builder.topic}:{builder.ns}:{builder.marker_id}",
                f"marker {builder.ns!r}/{builder.marker_id} on {builder.topic}: {dropped} non-finite points dropped")
    return fixed


def _drop_unshown(geometries: list[MarkerGeometry], index_f: NDArray[np.int32]
                  ) -> tuple[list[MarkerGeometry], NDArray[np.int32]]:
    """Keep only geometries shown at some frame, re-indexed in order of first use."""
    used = np.unique(index_f[index_f >= 0])
    remap = np.full(len(geometries) + 1, -1, np.int32)
    remap[used] = np.arange(used.size, dtype=np.int32)
    return [geometries[i] for i in used], remap[index_f]


def _collection_names(builders: Iterable[_TrackBuilder]) -> dict[tuple[str, str, int], str]:
    """``markers/<ns>/<id>``, or ``markers/<ns>/<id>@<topic>`` when two topics share an (ns, id)."""
    topics: dict[tuple[str, int], set[str]] = {}
    for b in builders:
        topics.setdefault((b.ns, b.marker_id), set()).add(b.topic)
    names: dict[tuple[str, str, int], str] = {}
    for (ns, marker_id), on in topics.items():
        for topic in on:
            name = f"markers/{ns}/{marker_id}"
            names[(topic, ns, marker_id)] = name if len(on) == 1 else f"{name}@{topic}"
    return names


# ----------------------------------------------------------------------------------------------------------------
# expanding one marker into its primitive geometry


def _points_and_colors(m: Any, report: _Reporter, topic: str, max_points: int
                       ) -> tuple[FloatArray, NDArray[np.float32] | None]:
    points = m.points
    if not (isinstance(points, np.ndarray) and points.dtype == np.float64 and points.ndim == 2):
        points = np.asarray(points if points is not None else _NO_POINTS, dtype=np.float64).reshape(-1, 3)
    if m.colors is None or len(m.colors) == 0:  # the common case, cheaply; finiteness is checked per track
        return points, None
    colors_in = np.asarray(m.colors if m.colors is not None else np.zeros((0, 4)), dtype=np.float64).reshape(-1, 4)
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        report.once(f"nan:{topic}:{m.ns}:{m.id}",
                    f"marker {m.ns!r}/{m.id} on {topic}: {int((~finite).sum())} non-finite points dropped")
    colors: NDArray[np.float32] | None = None
    if colors_in.shape[0] == points.shape[0] and points.shape[0] > 0:
        base_alpha = float(np.asarray(m.color, dtype=np.float64).reshape(4)[3])
        colors = srgb_to_linear(colors_in)
        colors[:, 3] *= base_alpha  # RViz: alpha = color.a x colors[i].a
        colors = colors[finite]
    elif colors_in.shape[0] not in (0, points.shape[0]):
        report.once(f"colors:{topic}:{m.ns}:{m.id}",
                    f"marker {m.ns!r}/{m.id} on {topic}: {colors_in.shape[0]} colors for {points.shape[0]} points; "
                    "using the marker colour")
    points = points[finite]
    return points, colors


def _thin(m: Any, points: FloatArray, colors: NDArray[np.float32] | None, group: int, report: _Reporter,
          topic: str, max_points: int) -> tuple[FloatArray, NDArray[np.float32] | None]:
    """Keep at most ``max_points`` points (whole groups of ``group`` points: pairs, triangles)."""
    if points.shape[0] <= max_points:
        return points, colors
    n_groups = points.shape[0] // group
    stride = int(np.ceil(points.shape[0] / max_points))
    keep = (np.arange(0, n_groups, stride)[:, None] * group + np.arange(group)[None, :]).reshape(-1)
    report.once(f"big:{topic}:{m.ns}:{m.id}",
                f"marker {m.ns!r}/{m.id} on {topic} ({TYPE_NAMES[int(m.type)]}) has {points.shape[0]} points, "
                f"more than {max_points}: drawing every {stride}th {'point' if group == 1 else 'element'}")
    return points[keep], None if colors is None else colors[keep]


_STRIP_EDGES: dict[int, NDArray[np.int32]] = {}
_NO_POINTS = np.zeros((0, 3))
_ORIGIN = np.zeros((1, 3))
_ORIGIN.setflags(write=False)


def _strip_edges(n: int) -> NDArray[np.int32]:
    """(n - 1, 2) edges of a polyline of n points (shared, read-only: strips of one length are common)."""
    edges = _STRIP_EDGES.get(n)
    if edges is None:
        i = np.arange(max(n - 1, 0), dtype=np.int32)
        edges = np.stack([i, i + 1], axis=1)
        edges.setflags(write=False)
        if len(_STRIP_EDGES) < 4096:
            _STRIP_EDGES[n] = edges
    return edges


def _expand(m: Any, report: _Reporter, topic: str, max_points: int) -> MarkerGeometry | None:
    """The geometry of one marker message, in its pose frame; None (reported) when nothing can be drawn."""
    marker_type = int(m.type)
    origin = _ORIGIN
    if marker_type in (CUBE, SPHERE, CYLINDER):
        return MarkerGeometry(points=origin)
    if marker_type in (CUBE_LIST, SPHERE_LIST, POINTS):
        points, colors = _points_and_colors(m, report, topic, max_points)
        points, colors = _thin(m, points, colors, 1, report, topic, max_points)
        return MarkerGeometry(points=points, colors=colors)
    if marker_type == LINE_STRIP:
        points, colors = _points_and_colors(m, report, topic, max_points)
        points, colors = _thin(m, points, colors, 1, report, topic, max_points)
        return MarkerGeometry(points=points, edges=_strip_edges(points.shape[0]), colors=colors)
    if marker_type == LINE_LIST:
        points, colors = _points_and_colors(m, report, topic, max_points)
        if points.shape[0] % 2:
            report.once(f"odd:{topic}:{m.ns}:{m.id}",
                        f"LINE_LIST {m.ns!r}/{m.id} on {topic} has an odd number of points; the last is ignored")
            points, colors = points[:-1], None if colors is None else colors[:-1]
        points, colors = _thin(m, points, colors, 2, report, topic, max_points)
        edges = np.arange(points.shape[0], dtype=np.int32).reshape(-1, 2)
        return MarkerGeometry(points=points, edges=edges, colors=colors)
    if marker_type == TRIANGLE_LIST:
        points, colors = _points_and_colors(m, report, topic, max_points)
        if points.shape[0] % 3:
            report.once(f"tri:{topic}:{m.ns}:{m.id}",
                        f"TRIANGLE_LIST {m.ns!r}/{m.id} on {topic} has {points.shape[0]} points, not a multiple of "
                        "3; the incomplete triangle is ignored")
            keep = points.shape[0] - points.shape[0] % 3
            points, colors = points[:keep], None if colors is None else colors[:keep]
        points, colors = _thin(m, points, colors, 3, report, topic, max_points)
        faces = np.arange(points.shape[0], dtype=np.int32).reshape(-1, 3)
        return MarkerGeometry(points=points * np.asarray(m.scale, dtype=np.float64).reshape(3), faces=faces,
                              colors=colors)
    if marker_type == ARROW:
        return _arrow(m, np.asarray(m.scale, dtype=np.float64).reshape(3), report, topic)
    if marker_type == TEXT_VIEW_FACING:
        return MarkerGeometry(points=origin, text=str(m.text))
    if marker_type == MESH_RESOURCE:
        if not str(m.mesh_resource):
            report.once(f"mesh:{topic}:{m.ns}:{m.id}",
                        f"MESH_RESOURCE {m.ns!r}/{m.id} on {topic} has an empty mesh_resource; skipped")
            return None
        return MarkerGeometry(points=origin, mesh_resource=str(m.mesh_resource),
                              mesh_use_embedded_materials=bool(getattr(m, "mesh_use_embedded_materials", False)))
    return None


ARROW_SEGMENTS = 16
ARROW_HEAD_FRACTION = 0.23  # RViz: the head is 23 % of a pose arrow's length


def arrow_mesh(start: Any, end: Any, shaft_diameter: float, head_diameter: float, head_length: float
               ) -> tuple[FloatArray, NDArray[np.int32]]:
    """A closed arrow mesh from ``start`` to ``end`` (3,): vertices (n, 3) metres, faces (k, 3)."""
    p0 = np.asarray(start, dtype=np.float64).reshape(3)
    p1 = np.asarray(end, dtype=np.float64).reshape(3)
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    x = axis / length
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(x, helper)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    head_length = min(max(head_length, 0.0), length)
    shaft_length = length - head_length
    angles = np.linspace(0.0, 2 * np.pi, ARROW_SEGMENTS, endpoint=False)
    ring = np.cos(angles)[:, None] * y + np.sin(angles)[:, None] * z  # (s, 3) unit circle around the axis
    r_shaft, r_head = shaft_diameter / 2.0, head_diameter / 2.0
    s = ARROW_SEGMENTS
    vertices = np.concatenate([
        p0 + r_shaft * ring,                          # 0..s-1     shaft bottom ring
        p0 + shaft_length * x + r_shaft * ring,       # s..2s-1    shaft top ring
        p0 + shaft_length * x + r_head * ring,        # 2s..3s-1   head base ring
        [p0, p0 + shaft_length * x, p1],              # 3s, 3s+1, 3s+2: bottom centre, head base centre, tip
    ])
    i = np.arange(s)
    j = (i + 1) % s
    bottom, head_centre, tip = 3 * s, 3 * s + 1, 3 * s + 2
    faces = np.concatenate([
        np.stack([np.full(s, bottom), j, i], axis=1),                 # bottom cap
        np.stack([i, j, s + j], axis=1), np.stack([i, s + j, s + i], axis=1),  # shaft side
        np.stack([np.full(s, head_centre), 2 * s + i, 2 * s + j], axis=1)[:, [0, 2, 1]],  # head base (facing back)
        np.stack([2 * s + i, 2 * s + j, np.full(s, tip)], axis=1),    # cone
    ]).astype(np.int32)
    return vertices, faces


def _arrow(m: Any, scale: FloatArray, report: _Reporter, topic: str) -> MarkerGeometry | None:
    points = np.asarray(m.points if m.points is not None else np.zeros((0, 3)), dtype=np.float64).reshape(-1, 3)
    if points.shape[0] == 2:
        # two points: scale.x shaft diameter, scale.y head diameter, scale.z head length (0: RViz's default share)
        length = float(np.linalg.norm(points[1] - points[0]))
        head_length = float(scale[2]) if scale[2] > 0 else ARROW_HEAD_FRACTION * length
        vertices, faces = arrow_mesh(points[0], points[1], float(scale[0]), float(scale[1]), head_length)
    elif points.shape[0] == 0:
        # from the pose: scale.x length, scale.y/z width/height of the head; the shaft is half as thick
        unit_v, faces = arrow_mesh((0, 0, 0), (1, 0, 0), 0.5, 1.0, ARROW_HEAD_FRACTION)
        vertices = unit_v * scale
    else:
        report.once(f"arrow:{topic}:{m.ns}:{m.id}",
                    f"ARROW {m.ns!r}/{m.id} on {topic} has {points.shape[0]} points (needs 0 or 2); skipped")
        return None
    if vertices.shape[0] == 0 or not np.isfinite(vertices).all():
        return None
    return MarkerGeometry(points=vertices, faces=faces)
