"""Planning markers onto replay frames (pure): :class:`MarkerTimelineBuilder` reduces whole messages to columns
with numpy and works out alive spans, poses and geometry tables at ``finish``."""

from __future__ import annotations

import mmap
from array import array
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.markers.model import (
    ADD,
    CUBE,
    CUBE_LIST,
    CYLINDER,
    DEFAULT_MAX_POINTS,
    DELETE,
    DELETEALL,
    KIND_OF_TYPE,
    LINE_STRIP,
    MODIFY_DEPRECATED,
    POINTS,
    SPHERE,
    SPHERE_LIST,
    TYPE_NAMES,
    FloatArray,
    Kind,
    MarkerEventLike,
    MarkerGeometries,
    MarkerGeometry,
    MarkerTimeline,
    MarkerTrack,
    TransformLookup,
    pose_matrices,
    srgb_to_linear,
)
from apollo_blender_core.planning.markers.shapes import Reporter, expand_marker, finite_geometries, geometry_key
from apollo_blender_core.session.decode.markers_cdr import MarkerBlock, paused_gc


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
    builder = MarkerTimelineBuilder(max_points=max_points)
    builder.add(sorted(events, key=lambda e: int(e.log_time_ns)))
    return builder.finish(stamps, fixed_frame=fixed_frame, lookup_many=lookup_many)


def _frame_stamps(frame_stamps_ns: Any) -> NDArray[np.int64]:
    """The replay frames' source stamps as a checked ``(F,)`` int64 array."""
    stamps = np.asarray(frame_stamps_ns, dtype=np.int64).reshape(-1)
    if stamps.size > 1 and np.any(np.diff(stamps) < 0):
        raise ReplayError("frame stamps must be non-decreasing; build them with apollo_blender_core.planning.replay")
    return stamps


_KINDS: tuple[Kind, ...] = ("cubes", "spheres", "cylinders", "lines", "triangles", "text", "mesh")
_N_TYPES = len(TYPE_NAMES)
_KIND_CODE = np.array([_KINDS.index(KIND_OF_TYPE[t]) for t in range(_N_TYPES)], np.int64)
# types whose geometry is their points unchanged (when they have one colour and not too many points), and types
# whose geometry is the origin (their size is the keyed scale)
_GIVEN = np.isin(np.arange(_N_TYPES), [LINE_STRIP, CUBE_LIST, SPHERE_LIST, POINTS])
_AT_ORIGIN = np.isin(np.arange(_N_TYPES), [CUBE, SPHERE, CYLINDER])
_FOREVER_NS = int(np.iinfo(np.int64).max)
_BATCH_ROWS = 512  # markers of one topic taken together (a large MarkerArray goes on its own)
_LOG_COLUMNS = ("i", "q", "q", "i", "q", "i", "q")  # array typecodes of the builder's log columns
_LOG_DTYPES: dict[str, np.dtype[Any]] = {"i": np.dtype(np.int32), "q": np.dtype(np.int64)}
_LOOK_WIDTH = 17  # position 3, orientation 4, scale 3, sRGB colour 4, frame code, frame_locked, per-point colours


class _RowStore:
    """Rows of one shape (a geometry's points, or a look's numbers) in slabs, each row with an id.

    Each track's last row is kept beside, so that a row equal to its track's previous one is not stored again: a
    marker republished unchanged costs one row. Slabs grow from a few rows (a store per line-strip length stays
    small) to 16 MB anonymous memory maps (:func:`_mapped_empty`), so copying the geometries out at ``finish``, slab
    by slab, never holds them twice.
    """

    SLAB_BYTES = 16 << 20
    FIRST_SLAB_ROWS = 64
    MAPPED_BYTES = 1 << 20  # slabs this large are memory maps

    def __init__(self, shape: tuple[int, ...], dtype: Any = np.float64, index: int = 0, strip: bool = False
                 ) -> None:
        self.shape = shape
        self.dtype = np.dtype(dtype)
        self.index = index  # position among the builder's point stores
        self.strip = strip  # rows are the points of LINE_STRIPs (edges follow from the point count)
        self.slab_rows = max(256, self.SLAB_BYTES // max(8, self.dtype.itemsize * int(np.prod(shape))))
        self.slabs: list[NDArray[Any] | None] = []
        self.ids: list[NDArray[np.int64]] = []
        self.starts: list[int] = []  # first row of each slab
        self.count = 0  # rows stored
        self._slot_of_track = np.full(0, -1, np.int64)
        self._last = np.zeros((0, *shape), self.dtype)  # each track's last row (by slot), and its id
        self._last_id = np.zeros(0, np.int64)
        self._slots_used = 0

    def _slots(self, tracks: NDArray[np.int64]) -> NDArray[np.int64]:
        top = int(tracks.max()) + 1
        if top > self._slot_of_track.size:
            grown = np.full(max(top, 2 * self._slot_of_track.size), -1, np.int64)
            grown[: self._slot_of_track.size] = self._slot_of_track
            self._slot_of_track = grown
        slots = self._slot_of_track[tracks]
        if (slots >= 0).all():
            return slots
        fresh = np.unique(tracks[slots < 0])
        first, need = self._slots_used, self._slots_used + fresh.size
        if need > self._last_id.size:  # grown by doubling: tracks may keep appearing all session long
            capacity = max(need, 2 * self._last_id.size)
            last = np.zeros((capacity, *self.shape), self.dtype)
            last[: self._slots_used] = self._last[: self._slots_used]
            last_id = np.full(capacity, -1, np.int64)
            last_id[: self._slots_used] = self._last_id[: self._slots_used]
            self._last, self._last_id = last, last_id
        self._slot_of_track[fresh] = first + np.arange(fresh.size)
        self._slots_used = need
        return self._slot_of_track[tracks]

    def add(self, tracks: NDArray[np.int64], rows: NDArray[Any], next_id: int) -> tuple[NDArray[np.int64], int]:
        """Ids of ``rows`` (in order; a track may come several times): the id of the same track's previous row
        where the row repeats it, else new ids from ``next_id`` on. Returns (ids, next free id)."""
        m = tracks.size
        order = np.argsort(tracks, kind="stable")  # each track's rows together, in their order
        tracks_sorted = tracks[order]
        slots = self._slots(tracks_sorted)
        rows = np.ascontiguousarray(rows, self.dtype)[order]
        # bitwise equality (as a content hash would): NaN equals NaN, -0.0 differs from 0.0
        bits = np.dtype(f"i{self.dtype.itemsize}")
        flat = rows.reshape(m, -1).view(bits)
        first = np.ones(m, bool)
        first[1:] = tracks_sorted[1:] != tracks_sorted[:-1]
        previous = np.empty_like(flat)
        previous[1:] = flat[:-1]
        previous[first] = self._last[slots[first]].reshape(-1, flat.shape[1]).view(bits)
        known = np.ones(m, bool)
        known[first] = self._last_id[slots[first]] >= 0
        repeat = known & (previous == flat).all(axis=1)
        new = np.flatnonzero(~repeat)
        ids = np.full(m, -1, np.int64)
        ids[new] = np.arange(next_id, next_id + new.size)
        seeded = first & repeat
        ids[seeded] = self._last_id[slots[seeded]]
        # a repeat takes its predecessor's id (the first row of each track always has one, so no track leaks)
        source = np.maximum.accumulate(np.where(ids >= 0, np.arange(m), 0))
        ids = ids[source]
        last = np.ones(m, bool)
        last[:-1] = first[1:]
        self._last[slots[last]] = rows[last]
        self._last_id[slots[last]] = ids[last]
        if new.size:
            self._append(rows[new], ids[new])
        out = np.empty(m, np.int64)
        out[order] = ids
        return out, next_id + new.size

    def _append(self, rows: NDArray[Any], ids: NDArray[np.int64]) -> None:
        done = 0
        while done < rows.shape[0]:
            if not self.slabs or self.count == self.starts[-1] + len(self.ids[-1]):
                self._new_slab()
            at = self.count - self.starts[-1]
            take = min(rows.shape[0] - done, len(self.ids[-1]) - at)
            slab = self.slabs[-1]
            assert slab is not None
            slab[at : at + take] = rows[done : done + take]
            self.ids[-1][at : at + take] = ids[done : done + take]
            self.count += take
            done += take

    def _new_slab(self) -> None:
        rows = min(self.slab_rows, self.FIRST_SLAB_ROWS if not self.ids else 4 * len(self.ids[-1]))
        size = rows * self.dtype.itemsize * int(np.prod(self.shape))
        slab = _mapped_empty((rows, *self.shape), self.dtype) if size >= self.MAPPED_BYTES else np.empty(
            (rows, *self.shape), self.dtype)
        self.slabs.append(slab)
        self.ids.append(np.empty(rows, np.int64))
        self.starts.append(self.count)

    def filled(self, s: int) -> int:
        """How many rows slab ``s`` holds."""
        return min(len(self.ids[s]), self.count - self.starts[s])

    def gather(self, rows: NDArray[np.int64]) -> NDArray[Any]:
        """The stored rows at positions ``rows``."""
        out = np.empty((rows.size, *self.shape), self.dtype)
        starts = np.array(self.starts, np.int64)
        slab_of = np.searchsorted(starts, rows, side="right") - 1
        for s in np.unique(slab_of).tolist():
            pick = slab_of == s
            slab = self.slabs[s]
            assert slab is not None
            out[pick] = slab[rows[pick] - starts[s]]
        return out


def _mapped_empty(shape: tuple[int, ...], dtype: Any) -> NDArray[Any]:
    """An uninitialised array in an anonymous memory map: its pages are committed one by one as they are written
    (numpy asks for 2 MB huge pages on large arrays, which scattered writes would commit whole) and go back to the
    system as soon as the array is freed."""
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if size == 0:
        return np.empty(shape, dtype)
    return np.frombuffer(mmap.mmap(-1, size), dtype).reshape(shape)


@dataclass
class _Track:
    topic: str
    ns: str
    marker_id: int
    kind: Kind


class MarkerTimelineBuilder:
    """Builds a :class:`MarkerTimeline` from markers fed as they were read, without keeping the messages: every
    marker is reduced, a few hundred at a time, to a few numbers in columns, and its geometry to an id (a geometry or
    pose equal to the marker's previous one is not stored again). So a reader can stream a long
    session through it and hold only the distinct geometries; ``finish`` works out the alive spans (ADD/MODIFY
    replaces, DELETE, DELETEALL by namespace, lifetimes) in bulk.

    ``add_block(topic, log_ns, block)`` or ``add(events)`` any number of times, then ``finish(frame_stamps_ns,
    fixed_frame=, lookup_many=)`` once. A topic may go back in time (``out_of_order`` tells): its rows are then put
    in log-time order at ``finish``, as :func:`build_marker_timeline` sorts events.
    """

    def __init__(self, *, max_points: int = DEFAULT_MAX_POINTS) -> None:
        self.max_points = max_points
        self.report = Reporter()
        self.num_events = 0
        self.out_of_order = False
        self._frame_counts: dict[str, int] = {}
        self._last_ns: dict[str, int] = {}
        # messages wait per topic until enough rows are together to be worth a numpy pass (topics are independent)
        self._pending: dict[str, list[tuple[int, MarkerBlock]]] = {}
        self._pending_rows: dict[str, int] = {}
        # identities (topic, ns, id) and tracks (identity, kind)
        self._identity_maps: dict[str, dict[tuple[str, int], int]] = {}
        self._identity_topic: list[str] = []
        self._identity_ns: list[str] = []
        self._track_of = np.full((0, len(_KINDS)), -1, np.int64)
        self._tracks: list[_Track] = []
        # one row per ADD or DELETE, in arrival order, in growable columns (numpy views them without a copy):
        # identity, log time, lifetime end, track (-1: DELETE), geometry id (-1: nothing to draw), look id, TF stamp
        self._log_columns = tuple(array(code) for code in _LOG_COLUMNS)
        self._rows = 0
        self._deleteall: list[tuple[int, int, str, str]] = []  # (rows before it, log time, topic, ns)
        # geometries: rows of (n, 3) points per (edges, n); others (arrows, triangles, text, ...) as objects
        self._point_stores: dict[tuple[bool, int], _RowStore] = {}
        self._store_list: list[_RowStore] = []
        self._geometry_store = array("i")  # per geometry id: index in _store_list, or -1 for an object
        self._geometry_row = array("q")  # row in that store, or index in _objects
        self._objects: list[MarkerGeometry] = []
        self._object_keys: dict[tuple[int, bytes], int] = {}
        self._looks = _RowStore((_LOOK_WIDTH,))
        self._frame_codes: dict[str, int] = {}
        self._frame_names: list[str] = []

    # -- feeding ---------------------------------------------------------------------------------------------------

    @property
    def frame_counts(self) -> dict[str, int]:
        """Marker count per header frame (to choose a fixed frame when there is neither TF nor robot)."""
        self._flush_all()
        return self._frame_counts

    def add(self, events: Iterable[MarkerEventLike]) -> None:
        """Feed marker events (any objects with ``log_time_ns``, ``topic`` and ``marker``), in arrival order."""
        with paused_gc():
            batch: list[Any] = []
            key: tuple[str, int] | None = None
            for event in events:
                k = (event.topic, int(event.log_time_ns))
                if k != key and batch:
                    self.add_block(key[0], key[1], MarkerBlock.from_markers(batch))  # type: ignore[index]
                    batch = []
                key = k
                batch.append(event.marker)
            if batch and key is not None:
                self.add_block(key[0], key[1], MarkerBlock.from_markers(batch))

    def add_block(self, topic: str, log_ns: int, block: MarkerBlock) -> None:
        """Feed the markers of one message (all at log time ``log_ns``); they apply in their order."""
        k = len(block)
        self.num_events += k
        if not k:
            return
        if log_ns < self._last_ns.get(topic, log_ns):
            self.out_of_order = True
        self._last_ns[topic] = log_ns
        self._pending.setdefault(topic, []).append((log_ns, block))
        self._pending_rows[topic] = rows = self._pending_rows.get(topic, 0) + k
        if rows >= _BATCH_ROWS:
            self._flush(topic)

    def _flush_all(self) -> None:
        for topic in list(self._pending):
            self._flush(topic)

    def _flush(self, topic: str) -> None:
        messages = self._pending.pop(topic, [])
        self._pending_rows.pop(topic, None)
        if not messages:
            return
        block = MarkerBlock.concatenate([b for _, b in messages])
        log_ns = np.repeat(np.array([t for t, _ in messages], np.int64), [len(b) for _, b in messages])
        with paused_gc():
            self._apply(topic, log_ns, block)

    def _apply(self, topic: str, log_ns: NDArray[np.int64], block: MarkerBlock) -> None:
        """Apply the rows of ``block`` (row ``i`` arrived at ``log_ns[i]``), in order."""
        types, actions = block.types, block.actions
        known = (types >= 0) & (types < _N_TYPES)
        adds = (actions == ADD) | (actions == MODIFY_DEPRECATED)
        deletes, deletealls = actions == DELETE, actions == DELETEALL
        if not (known | ~adds).all() or not (adds | deletes | deletealls).all():
            self._report_unknown(topic, block, known, adds | deletes | deletealls)
        logged = (adds & known) | deletes
        if deletealls.any():
            before = np.cumsum(logged) - logged
            for i in np.flatnonzero(deletealls).tolist():
                self._deleteall.append((self._rows + int(before[i]), int(log_ns[i]), topic, block.ns[i]))
        rows = np.flatnonzero(logged)
        if rows.size:
            self._log(topic, log_ns[rows], block, rows, self._identities(topic, block, rows))

    def _report_unknown(self, topic: str, block: MarkerBlock, known: NDArray[np.bool_],
                        valid_action: NDArray[np.bool_]) -> None:
        for i in range(len(block)):
            action, marker_type = int(block.actions[i]), int(block.types[i])
            name = f"marker {block.ns[i]!r}/{int(block.ids[i])} on {topic}"
            if not valid_action[i]:
                self.report.once(f"action:{topic}:{action}", f"{name}: unknown action {action}, ignored "
                                 "(ADD/MODIFY=0, DELETE=2, DELETEALL=3)")
            elif action in (ADD, MODIFY_DEPRECATED) and not known[i]:
                self.report.once(f"type:{topic}:{marker_type}",
                                 f"{name}: unknown marker type {marker_type}, skipped "
                                 f"(known: {', '.join(f'{k}={v}' for k, v in TYPE_NAMES.items())})")

    def _identities(self, topic: str, block: MarkerBlock, rows: NDArray[np.int64]) -> NDArray[np.int64]:
        known = self._identity_maps.setdefault(topic, {})
        all_rows = rows.size == len(block)
        ns = block.ns if all_rows else [block.ns[r] for r in rows.tolist()]
        keys = list(zip(ns, (block.ids if all_rows else block.ids[rows]).tolist(), strict=True))
        found = list(map(known.get, keys))
        if None in found:
            for j, key in enumerate(keys):
                if found[j] is None:
                    index = known.get(key)
                    if index is None:
                        index = known[key] = len(self._identity_topic)
                        self._identity_topic.append(topic)
                        self._identity_ns.append(key[0])
                    found[j] = index
        return np.array(found, np.int64)

    def _track_ids(self, topic: str, block: MarkerBlock, rows: NDArray[np.int64], identity: NDArray[np.int64],
                   kind: NDArray[np.int64]) -> NDArray[np.int64]:
        n_identities = len(self._identity_topic)
        if n_identities > self._track_of.shape[0]:
            grown = np.full((max(n_identities, 2 * self._track_of.shape[0]), len(_KINDS)), -1, np.int64)
            grown[: self._track_of.shape[0]] = self._track_of
            self._track_of = grown
        tracks = self._track_of[identity, kind]
        for j in np.flatnonzero(tracks < 0).tolist():
            i, kd = int(identity[j]), int(kind[j])
            if self._track_of[i, kd] < 0:
                self._track_of[i, kd] = len(self._tracks)
                r = int(rows[j])
                self._tracks.append(_Track(topic, block.ns[r], int(block.ids[r]), _KINDS[kd]))
            tracks[j] = self._track_of[i, kd]
        return tracks

    def _log(self, topic: str, log_ns: NDArray[np.int64], block: MarkerBlock, rows: NDArray[np.int64],
             identity: NDArray[np.int64]) -> None:
        """Append the rows of ADDs (with their geometry and look) and DELETEs (``log_ns`` per row)."""
        n = rows.size
        types = block.types[rows]
        add = (block.actions[rows] != DELETE)
        track = np.full(n, -1, np.int64)
        geometry = np.full(n, -1, np.int64)
        look = np.full(n, -1, np.int64)
        lifetime = block.lifetime_ns[rows]
        end = np.where(lifetime > 0, log_ns + lifetime, _FOREVER_NS)
        stamps = block.stamps_ns[rows]
        stamps = np.where(stamps != 0, stamps, log_ns)
        a = np.flatnonzero(add)
        if a.size:
            add_rows = rows[a]
            track[a] = tracks = self._track_ids(topic, block, add_rows, identity[a], _KIND_CODE[types[a]])
            geometry[a], per_point_colors = self._geometries(topic, block, add_rows, tracks)
            look[a] = self._look_ids(block, add_rows, tracks, per_point_colors)
            frames = block.frame_ids if add_rows.size == len(block) else [block.frame_ids[r] for r in add_rows]
            for frame_id in set(frames):
                self._frame_counts[frame_id] = self._frame_counts.get(frame_id, 0) + frames.count(frame_id)
        for column, code, values in zip(self._log_columns, _LOG_COLUMNS, (
                identity, log_ns, end, track, geometry, look, stamps), strict=True):
            column.frombytes(np.ascontiguousarray(values, _LOG_DTYPES[code]).tobytes())
        self._rows += n

    def _geometries(self, topic: str, block: MarkerBlock, rows: NDArray[np.int64], tracks: NDArray[np.int64]
                    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Geometry ids of ADD rows, and which have per-point colours: points taken as they are go to a row store
        in bulk; everything else is expanded marker by marker."""
        types = block.types[rows]
        n_points, n_colors = block.point_counts()[rows], block.color_counts()[rows]
        given = _GIVEN[types] & (n_colors == 0) & (n_points <= self.max_points)
        origin = _AT_ORIGIN[types]
        ids = np.full(rows.size, -1, np.int64)
        per_point_colors = np.zeros(rows.size, bool)
        uniform = isinstance(block.points, np.ndarray)
        at_origin = np.flatnonzero(origin)
        if at_origin.size:
            ids[at_origin] = self._store_points(False, tracks[at_origin], np.zeros((at_origin.size, 1, 3)))
        for strip in (True, False):
            pick = np.flatnonzero(given & ((types == LINE_STRIP) == strip))
            for n in np.unique(n_points[pick]).tolist():
                part = pick[n_points[pick] == n]
                if uniform:
                    points = block.points[rows[part]]
                else:
                    points = np.stack([block.points[r] for r in rows[part].tolist()]).reshape(-1, n, 3)
                ids[part] = self._store_points(strip, tracks[part], points)
        for j in np.flatnonzero(~(given | origin)).tolist():
            ids[j], per_point_colors[j] = self._object(topic, block.row(int(rows[j])), int(tracks[j]))
        return ids, per_point_colors

    def _store_points(self, strip: bool, tracks: NDArray[np.int64], points: FloatArray) -> NDArray[np.int64]:
        n = points.shape[1]
        store = self._point_stores.get((strip, n))
        if store is None:
            store = self._point_stores[strip, n] = _RowStore((n, 3), np.float32, len(self._store_list), strip)
            self._store_list.append(store)
        first_row, next_id = store.count, len(self._geometry_store)
        ids, end_id = store.add(tracks, points, next_id)
        if end_id > next_id:
            self._geometry_store.extend([store.index] * (end_id - next_id))
            self._geometry_row.frombytes(np.arange(first_row, first_row + end_id - next_id, dtype=np.int64).tobytes())
        return ids

    def _object(self, topic: str, m: Any, track: int) -> tuple[int, bool]:
        geometry = expand_marker(m, self.report, topic, self.max_points)
        if geometry is None:
            return -1, False
        key = (track, geometry_key(geometry, int(m.type)))
        index = self._object_keys.get(key)
        if index is None:
            index = self._object_keys[key] = len(self._geometry_store)
            geometry.points = np.array(geometry.points, np.float64)
            self._geometry_store.append(-1)
            self._geometry_row.append(len(self._objects))
            self._objects.append(geometry)
        return index, geometry.colors is not None

    def _look_ids(self, block: MarkerBlock, rows: NDArray[np.int64], tracks: NDArray[np.int64],
                  per_point_colors: NDArray[np.bool_]) -> NDArray[np.int64]:
        looks = np.empty((rows.size, _LOOK_WIDTH))
        looks[:, :10] = block.pose[rows]
        looks[:, 10:14] = block.color[rows]
        frame_ids = block.frame_ids
        if frame_ids.count(frame_ids[0]) == len(frame_ids):
            looks[:, 14] = self._frame_code(frame_ids[0])
        else:
            looks[:, 14] = [self._frame_code(frame_ids[r]) for r in rows.tolist()]
        looks[:, 15] = block.frame_locked[rows]
        looks[:, 16] = per_point_colors
        ids, _ = self._looks.add(tracks, looks, self._looks.count)
        return ids

    def _frame_code(self, frame_id: str) -> int:
        code = self._frame_codes.get(frame_id)
        if code is None:
            code = self._frame_codes[frame_id] = len(self._frame_names)
            self._frame_names.append(frame_id)
        return code

    # -- finishing -------------------------------------------------------------------------------------------------

    def finish(self, frame_stamps_ns: Any, *, fixed_frame: str, lookup_many: TransformLookup | None = None
               ) -> MarkerTimeline:
        """The timeline on the given frames (as :func:`build_marker_timeline`); the builder is spent after."""
        stamps = _frame_stamps(frame_stamps_ns)
        self._flush_all()
        with paused_gc():
            return self._finish(stamps, fixed_frame, lookup_many)

    def _columns(self) -> tuple[NDArray[Any], ...]:
        return tuple(np.frombuffer(column, _LOG_DTYPES[code]) if self._rows else np.zeros(0, _LOG_DTYPES[code])
                     for column, code in zip(self._log_columns, _LOG_COLUMNS, strict=True))

    def _ends(self, identity: NDArray[np.int64], t: NDArray[np.int64], end: NDArray[np.int64],
              deletealls: list[tuple[int, int, str, str]]) -> NDArray[np.int64]:
        """Where every version ends: its lifetime, the next ADD/DELETE of its identity, or a DELETEALL between."""
        n = identity.size
        order = np.argsort(identity, kind="stable")
        same = identity[order][1:] == identity[order][:-1]
        next_row = np.full(n, n, np.int64)
        next_row[order[:-1]] = np.where(same, order[1:], n)
        end = np.minimum(end, np.where(next_row < n, t[np.minimum(next_row, n - 1)], _FOREVER_NS))
        if deletealls:
            topics = np.array(self._identity_topic, dtype=object)[identity]
            namespaces = np.array(self._identity_ns, dtype=object)[identity]
            groups: dict[tuple[str, str], list[tuple[int, int]]] = {}
            for before, log_ns, topic, ns in deletealls:
                groups.setdefault((topic, ns), []).append((before, log_ns))
            seq = np.arange(n)
            for (topic, ns), entries in groups.items():
                rows = np.flatnonzero((topics == topic) & ((namespaces == ns) if ns else True))
                if not rows.size:
                    continue
                positions = np.array([e[0] for e in entries], np.int64)
                at = np.array([e[1] for e in entries], np.int64)
                # the first DELETEALL after the row ends it (one after the identity's next message ends nothing
                # new: a topic's messages come in time order, so the next message ended the version already)
                k = np.searchsorted(positions, seq[rows], side="right")
                hit = k < positions.size
                end[rows[hit]] = np.minimum(end[rows[hit]], at[k[hit]])
        return end

    def _finish(self, stamps: NDArray[np.int64], fixed_frame: str, lookup_many: TransformLookup | None
                ) -> MarkerTimeline:
        columns, deletealls = self._columns(), self._deleteall
        if self.out_of_order:
            columns, deletealls = _in_time_order(columns, deletealls)
        identity, t, end, track, geometry, look, tf_stamps = columns
        self._log_columns = tuple(array(code) for code in _LOG_COLUMNS)  # spent: freed with the views below
        self._identity_maps, self._track_of = {}, self._track_of[:0]
        timeline = MarkerTimeline(frame_stamps_ns=stamps, fixed_frame=fixed_frame, num_events=self.num_events)
        report = self.report
        if identity.size:
            end = self._ends(identity, t, end, deletealls)
            firsts = np.searchsorted(stamps, t, side="left")
            stops = np.searchsorted(stamps, end, side="left")
            # a version alive only between two frames, or with nothing to draw, is never shown
            shown = np.flatnonzero((track >= 0) & (geometry >= 0) & (stops > firsts) & (end > t))
            order = shown[np.argsort(track[shown], kind="stable")]
            bounds = np.flatnonzero(np.diff(track[order])) + 1
            tf = _TFCache(fixed_frame, lookup_many, report)
            planned: list[tuple[int, tuple[Any, ...], NDArray[np.int64]]] = []
            for rows in np.split(order, bounds) if order.size else []:
                spans = _Spans(firsts[rows], stops[rows], geometry[rows], look[rows], tf_stamps[rows])
                tr = int(track[rows[0]])
                frames = _fill_frames(spans, self._tracks[tr].topic, self._look_table(spans), tf, stamps)
                used = np.unique(frames[0][frames[0] >= 0])
                if used.size:
                    planned.append((tr, frames, used))
            tables = self._geometry_tables([used for _, _, used in planned])
            names = _collection_names(self._tracks)
            for (tr, (index_f, look_f, T, scale, color), used), table in zip(planned, tables, strict=True):
                info = self._tracks[tr]
                index = np.where(index_f >= 0, np.searchsorted(used, index_f), -1).astype(np.int32)
                table = finite_geometries(table, report, info)
                timeline.tracks.append(MarkerTrack(
                    topic=info.topic, ns=info.ns, marker_id=info.marker_id, kind=info.kind,
                    collection_name=names[(info.topic, info.ns, info.marker_id)], geometries=table,
                    geometry_index=index, look_index=look_f.astype(np.int32), look_pose=T, look_scale=scale,
                    look_color=color))
        timeline.tracks.sort(key=lambda tk: (tk.collection_name, tk.kind))
        timeline.problems = report.messages
        return timeline

    def _look_table(self, spans: _Spans) -> _Looks:
        """The distinct looks of a track's versions; ``spans.look`` is renumbered to index them."""
        ids, spans.look = np.unique(spans.look, return_inverse=True)
        rows = self._looks.gather(ids)
        frame_codes = rows[:, 14].astype(np.int64).tolist()
        per_point = rows[:, 16] > 0
        color = srgb_to_linear(rows[:, 10:14])
        color[per_point] = _WHITE
        return _Looks(frame_ids=[self._frame_names[c] for c in frame_codes], locked=rows[:, 15] > 0,
                      T=pose_matrices(rows[:, 0:3], rows[:, 3:7]), scale=rows[:, 7:10], color=color)

    def _geometry_tables(self, used: list[NDArray[np.int64]]) -> list[MarkerGeometries]:
        """One table per track of its used geometry ids (sorted), copied out of the stores, which are emptied slab
        by slab so that the geometries are never held twice."""
        n_geometries = len(self._geometry_store)
        store_of = np.frombuffer(self._geometry_store, np.int32) if n_geometries else np.zeros(0, np.int32)
        row_of = np.frombuffer(self._geometry_row, np.int64) if n_geometries else np.zeros(0, np.int64)
        stores = self._store_list
        sizes = np.array([s.shape[0] for s in stores], np.int64)
        strip_stores = np.array([s.strip for s in stores], bool)

        layout = []
        total = 0
        for ids in used:
            of_store = store_of[ids]
            n_points = np.where(of_store >= 0, sizes[np.maximum(of_store, 0)] if sizes.size else 0, 0)
            for j in np.flatnonzero(of_store < 0).tolist():
                n_points[j] = len(self._objects[int(row_of[ids[j]])].points)
            offsets = np.concatenate([[0], np.cumsum(n_points)]).astype(np.int64)
            layout.append((ids, offsets, total))
            total += int(offsets[-1])
        points = _mapped_empty((total, 3), np.float32)  # filled in slab order, i.e. scattered
        # where every geometry goes: the first point's row in ``points`` (-1: unused)
        destination = np.full(n_geometries, -1, np.int64)
        for ids, offsets, base in layout:
            destination[ids] = base + offsets[:-1]
        for store in stores:
            n = store.shape[0]
            for s, slab in enumerate(store.slabs):
                if slab is None:
                    continue
                filled = store.filled(s)
                dest = destination[store.ids[s][:filled]]
                keep = dest >= 0
                if keep.any():
                    rows = (dest[keep][:, None] + np.arange(n)[None, :]).reshape(-1)
                    points[rows] = slab[:filled][keep].reshape(-1, 3)
                store.slabs[s] = None  # freed as soon as copied out
        tables = []
        for ids, offsets, base in layout:
            in_store = store_of[ids] >= 0
            for j in np.flatnonzero(~in_store).tolist():
                g = self._objects[int(row_of[ids[j]])]
                points[base + offsets[j] : base + offsets[j + 1]] = g.points
            tables.append(self._table(ids, points[base : base + offsets[-1]], offsets, strip_stores, store_of,
                                      row_of))
        self._objects, self._object_keys, self._point_stores, self._store_list = [], {}, {}, []
        self._geometry_store, self._geometry_row = array("i"), array("q")
        return tables

    def _table(self, ids: NDArray[np.int64], points: NDArray[np.float32], offsets: NDArray[np.int64],
               strip_stores: NDArray[np.bool_], store_of: NDArray[np.int32], row_of: NDArray[np.int64]
               ) -> MarkerGeometries:
        """The table of a track's geometries ``ids`` whose points are already in place; line strips from the
        stores keep their edges implicit, objects bring theirs."""
        g_count = ids.size
        stores = store_of[ids]
        in_store = stores >= 0
        strips = np.zeros(g_count, bool)
        strips[in_store] = strip_stores[stores[in_store]]
        objects = {j: self._objects[int(row_of[ids[j]])] for j in np.flatnonzero(~in_store).tolist()}
        if not objects:
            return MarkerGeometries(points, offsets, strips=strips)
        n_edges = np.zeros(g_count, np.int64)
        n_faces = np.zeros(g_count, np.int64)
        for j, g in objects.items():
            n_edges[j] = 0 if g.edges is None else len(g.edges)
            n_faces[j] = 0 if g.faces is None else len(g.faces)
        edge_offsets = np.concatenate([[0], np.cumsum(n_edges)]).astype(np.int64)
        face_offsets = np.concatenate([[0], np.cumsum(n_faces)]).astype(np.int64)
        edges = np.empty((int(edge_offsets[-1]), 2), np.int32)
        faces = np.empty((int(face_offsets[-1]), 3), np.int32)
        has_colors = np.zeros(g_count, bool)
        colors = None
        texts, resources, embedded = [""] * g_count, [""] * g_count, [False] * g_count
        for j, g in objects.items():
            if g.edges is not None:
                edges[edge_offsets[j] : edge_offsets[j + 1]] = g.edges
            if g.faces is not None:
                faces[face_offsets[j] : face_offsets[j + 1]] = g.faces
            if g.colors is not None:
                if colors is None:
                    colors = np.ones((points.shape[0], 4), np.float32)
                colors[offsets[j] : offsets[j + 1]] = g.colors
                has_colors[j] = True
            texts[j], resources[j], embedded[j] = g.text, g.mesh_resource, g.mesh_use_embedded_materials
        return MarkerGeometries(points, offsets, edges=edges, edge_offsets=edge_offsets, faces=faces,
                                face_offsets=face_offsets, colors=colors, has_colors=has_colors, texts=texts,
                                mesh_resources=resources, embedded=embedded, strips=strips)


def _in_time_order(columns: tuple[NDArray[Any], ...], deletealls: list[tuple[int, int, str, str]]
                   ) -> tuple[tuple[NDArray[Any], ...], list[tuple[int, int, str, str]]]:
    """The log rows sorted by log time (arrival order among equal times), and every DELETEALL's position among
    them: what a topic that went back in time would have given in order. Geometry and look ids are references to
    content, so they stay valid."""
    order = np.argsort(columns[1], kind="stable")
    columns = tuple(column[order] for column in columns)
    t = columns[1]
    moved = []
    for before, log_ns, topic, ns in deletealls:
        lo, hi = np.searchsorted(t, log_ns, side="left"), np.searchsorted(t, log_ns, side="right")
        # rows at the same time keep their arrival order: those that came before the DELETEALL stay before it
        moved.append((int(lo + np.searchsorted(order[lo:hi], before, side="left")), log_ns, topic, ns))
    moved.sort(key=lambda d: d[0])  # positions per topic must increase, as _ends searches them
    return columns, moved


_WHITE = np.ones(4, np.float32)


@dataclass
class _Spans:
    """The shown versions of one track (K rows): frame range [first, stop), geometry id, look, TF stamp."""

    firsts: NDArray[np.int64]
    stops: NDArray[np.int64]
    geometry: NDArray[np.int64]
    look: NDArray[np.int64]
    stamps: NDArray[np.int64]


@dataclass
class _Looks:
    """The distinct looks of one track (L rows): frame, frame_locked, pose (L, 4, 4), scale (L, 3), linear colour."""

    frame_ids: list[str]
    locked: NDArray[np.bool_]
    T: FloatArray
    scale: FloatArray
    color: NDArray[np.float32]


def _fill_frames(spans: _Spans, topic: str, looks: _Looks, tf: _TFCache, frame_stamps: NDArray[np.int64]
                 ) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray, NDArray[np.float32]]:
    """A track on the frames, in bulk: ``(geometry id per frame, look row per frame, poses (L, 4, 4), scales
    (L, 3), colours (L, 4))`` (-1 where not alive). Versions placed once are posed with one TF lookup per frame
    name, and consecutive versions with the same pose and look share a row; frame-locked versions get one row per
    frame, from TF at that frame."""
    n = frame_stamps.size
    index_f = np.full(n, -1, np.int64)
    look_f = np.full(n, -1, np.int64)
    T_rows: list[FloatArray] = []
    scale_rows: list[FloatArray] = []
    color_rows: list[NDArray[np.float32]] = []
    count = 0
    fixed_look = np.array([tf.is_fixed(f) for f in looks.frame_ids], dtype=bool)
    locked_look = looks.locked & ~fixed_look
    frame_look = np.array(looks.frame_ids, dtype=object)

    locked = locked_look[spans.look]
    placed = np.flatnonzero(~locked)
    if placed.size:
        look = spans.look[placed]
        T_span = looks.T[look]
        keep = np.ones(placed.size, bool)
        # markers in another frame: the transform to the fixed frame at their stamp, one lookup per frame name
        moving = ~fixed_look[look]
        for frame_id in sorted(set(frame_look[look[moving]].tolist())):
            rows = np.flatnonzero((frame_look[look] == frame_id) & moving)
            T_frame = tf.placed_transforms(topic, frame_id, spans.stamps[placed[rows]])
            ok = np.isfinite(T_frame).all(axis=(1, 2))
            T_span[rows[ok]] = T_frame[ok] @ T_span[rows[ok]]
            keep[rows[~ok]] = False
        placed, look, T_span = placed[keep], look[keep], T_span[keep]
        if placed.size:
            # one row per run of versions with the same pose and look
            new = np.ones(placed.size, bool)
            new[1:] = (look[1:] != look[:-1]) | np.any(T_span[1:] != T_span[:-1], axis=(1, 2))
            row_of = count + np.cumsum(new) - 1
            T_rows.append(T_span[new])
            scale_rows.append(looks.scale[look[new]])
            color_rows.append(looks.color[look[new]])
            count += int(new.sum())
            firsts, lengths = spans.firsts[placed], spans.stops[placed] - spans.firsts[placed]
            rows_f = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths - firsts, lengths)
            which = np.repeat(np.arange(placed.size), lengths)
            index_f[rows_f] = spans.geometry[placed][which]
            look_f[rows_f] = row_of[which]
    for k in np.flatnonzero(locked).tolist():  # frame-locked: one pose per frame, from TF at every frame
        first, stop, lk = int(spans.firsts[k]), int(spans.stops[k]), int(spans.look[k])
        T_locked = tf.locked_transforms(topic, looks.frame_ids[lk], frame_stamps[first:stop])
        if T_locked is None:
            continue
        T = T_locked @ looks.T[lk]
        ok = np.isfinite(T).all(axis=(1, 2))
        rows_locked = np.arange(first, stop)[ok]
        index_f[rows_locked] = spans.geometry[k]
        look_f[rows_locked] = count + np.arange(rows_locked.size)
        T_rows.append(T[ok])
        scale_rows.append(np.repeat(looks.scale[lk : lk + 1], rows_locked.size, axis=0))
        color_rows.append(np.repeat(looks.color[lk : lk + 1], rows_locked.size, axis=0))
        count += rows_locked.size
    if not T_rows:
        return index_f, look_f, np.zeros((0, 4, 4)), np.zeros((0, 3)), np.zeros((0, 4), np.float32)
    return index_f, look_f, np.concatenate(T_rows), np.concatenate(scale_rows), np.concatenate(color_rows)


class _TFCache:
    """Marker poses in the fixed frame; placed-once lookups and marker poses are cached."""

    def __init__(self, fixed_frame: str, lookup_many: TransformLookup | None, report: Reporter) -> None:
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


def _collection_names(builders: Iterable[_Track]) -> dict[tuple[str, str, int], str]:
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
