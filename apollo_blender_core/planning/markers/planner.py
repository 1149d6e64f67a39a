"""Planning markers onto replay frames (pure): :class:`MarkerTimelineBuilder` reduces whole messages to columns
with numpy and works out alive spans, poses and geometry tables at ``finish``."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.frame_time import arrival_stamps
from apollo_blender_core.planning.markers.actions import lifetime_ends, marker_actions
from apollo_blender_core.planning.markers.frame_stage import (
    LOOK_WIDTH,
    DeleteAll,
    Spans,
    TFCache,
    TrackFrames,
    collection_names,
    fill_frames,
    geometry_tables,
    in_time_order,
    look_table,
    version_ends,
)
from apollo_blender_core.planning.markers.model import (
    CUBE,
    CUBE_LIST,
    CYLINDER,
    DEFAULT_MAX_POINTS,
    DELETE,
    KIND_OF_TYPE,
    LINE_STRIP,
    POINTS,
    SPHERE,
    SPHERE_LIST,
    TYPE_NAMES,
    Kind,
    MarkerEventLike,
    MarkerTimeline,
    MarkerTrack,
    TrackIdentity,
    TransformLookup,
)
from apollo_blender_core.planning.markers.row_store import GeometryStore, LogColumns, RowStore
from apollo_blender_core.planning.markers.shapes import Reporter, expand_marker, finite_geometries, geometry_key
from apollo_blender_core.session.decode.marker_events import MarkerBlock, MarkerLike, paused_gc


def build_marker_timeline(
    events: Iterable[MarkerEventLike],
    frame_stamps_ns: ArrayLike,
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


def _frame_stamps(frame_stamps_ns: ArrayLike) -> NDArray[np.int64]:
    """The replay frames' source stamps as a checked ``(F,)`` int64 array."""
    stamps = np.asarray(frame_stamps_ns, dtype=np.int64).reshape(-1)
    if stamps.size > 1 and np.any(np.diff(stamps) < 0):
        raise ReplayError("frame stamps must be non-decreasing; build them with "
                          "apollo_blender_core.planning.replay_plan")
    return stamps


_KINDS: tuple[Kind, ...] = ("cubes", "spheres", "cylinders", "lines", "triangles", "text", "mesh")
_N_TYPES = len(TYPE_NAMES)
_KIND_CODE = np.array([_KINDS.index(KIND_OF_TYPE[t]) for t in range(_N_TYPES)], np.int64)
# types whose geometry is their points unchanged (when they have one colour and not too many points), and types
# whose geometry is the origin (their size is the keyed scale)
_GIVEN = np.isin(np.arange(_N_TYPES), [LINE_STRIP, CUBE_LIST, SPHERE_LIST, POINTS])
_AT_ORIGIN = np.isin(np.arange(_N_TYPES), [CUBE, SPHERE, CYLINDER])
_BATCH_ROWS = 4096  # markers of one topic taken together (a large MarkerArray goes on its own)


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
        self._pending: dict[str, list[tuple[NDArray[np.int64], MarkerBlock]]] = {}
        self._pending_rows: dict[str, int] = {}
        # identities (topic, ns, id) and tracks (identity, kind)
        self._identity_maps: dict[str, dict[tuple[str, int], int]] = {}
        self._last_identities: dict[str, tuple[list[str], NDArray[np.int64], NDArray[np.int64]]] = {}
        self._identity_topic: list[str] = []
        self._identity_ns: list[str] = []
        self._track_of = np.full((0, len(_KINDS)), -1, np.int64)
        self._tracks: list[TrackIdentity] = []
        self._log = LogColumns()  # one row per ADD or DELETE, in arrival order
        self._deleteall: list[DeleteAll] = []
        self._geometry_store = GeometryStore()
        self._looks = RowStore((LOOK_WIDTH,))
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
            batch: list[MarkerLike] = []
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
        self.add_rows(topic, np.full(len(block), log_ns, np.int64), block)

    def add_rows(self, topic: str, log_ns: NDArray[np.int64], block: MarkerBlock) -> None:
        """Feed the markers of one or more messages of ``topic``, in arrival order: row ``i`` of ``block`` was
        logged at ``log_ns[i]``."""
        k = len(block)
        self.num_events += k
        if not k:
            return
        first, last = int(log_ns[0]), int(log_ns[-1])
        if first < self._last_ns.get(topic, first) or (k > 1 and bool((log_ns[1:] < log_ns[:-1]).any())):
            self.out_of_order = True
        self._last_ns[topic] = last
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
        log_ns = np.concatenate([t for t, _ in messages])
        with paused_gc():
            self._apply(topic, log_ns, block)

    def _apply(self, topic: str, log_ns: NDArray[np.int64], block: MarkerBlock) -> None:
        """Apply the rows of ``block`` (row ``i`` arrived at ``log_ns[i]``), in order."""
        actions = marker_actions(topic, block, self.report)
        logged = actions.versions | actions.deletes
        if actions.deletealls.any():
            before: NDArray[np.int64] = np.cumsum(logged) - logged
            for i in np.flatnonzero(actions.deletealls).tolist():
                self._deleteall.append((self._log.rows + int(before[i]), int(log_ns[i]), topic, block.ns[i]))
        rows = np.flatnonzero(logged)
        if rows.size:
            self._log_rows(topic, log_ns[rows], block, rows, self._identities(topic, block, rows))

    def _identities(self, topic: str, block: MarkerBlock, rows: NDArray[np.int64]) -> NDArray[np.int64]:
        known = self._identity_maps.setdefault(topic, {})
        all_rows = rows.size == len(block)
        last = self._last_identities.get(topic)
        if all_rows and last is not None and last[0] == block.ns and np.array_equal(last[1], block.ids):
            return last[2]  # the same markers as the topic's previous batch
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
        identities = np.array(found, np.int64)
        if all_rows:
            identities.setflags(write=False)
            self._last_identities[topic] = (block.ns, block.ids, identities)
        return identities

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
                self._tracks.append(TrackIdentity(topic, block.ns[r], int(block.ids[r]), _KINDS[kd]))
            tracks[j] = self._track_of[i, kd]
        return tracks

    def _log_rows(self, topic: str, log_ns: NDArray[np.int64], block: MarkerBlock, rows: NDArray[np.int64],
                  identity: NDArray[np.int64]) -> None:
        """Append the rows of ADDs (with their geometry and look) and DELETEs (``log_ns`` per row)."""
        n = rows.size
        types = block.types[rows]
        add = (block.actions[rows] != DELETE)
        track = np.full(n, -1, np.int64)
        geometry = np.full(n, -1, np.int64)
        look = np.full(n, -1, np.int64)
        end = lifetime_ends(log_ns, block.lifetime_ns[rows])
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
        self._log.append(identity, log_ns, end, track, geometry, look, stamps)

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
            ids[at_origin] = self._geometry_store.add_points(False, tracks[at_origin], np.zeros((at_origin.size, 1, 3)))
        for strip in (True, False):
            pick = np.flatnonzero(given & ((types == LINE_STRIP) == strip))
            for n in np.unique(n_points[pick]).tolist():
                part = pick[n_points[pick] == n]
                if isinstance(block.points, np.ndarray) and part.size == len(block):
                    points = block.points  # every row of the block (the usual case): no gather
                elif uniform:
                    points = block.points[rows[part]]
                else:
                    points = np.stack([block.points[r] for r in rows[part].tolist()]).reshape(-1, n, 3)
                ids[part] = self._geometry_store.add_points(strip, tracks[part], points)
        for j in np.flatnonzero(~(given | origin)).tolist():
            ids[j], per_point_colors[j] = self._object(topic, block.row(int(rows[j])), int(tracks[j]))
        return ids, per_point_colors

    def _object(self, topic: str, m: MarkerLike, track: int) -> tuple[int, bool]:
        geometry = expand_marker(m, self.report, topic, self.max_points)
        if geometry is None:
            return -1, False
        index = self._geometry_store.add_object(track, geometry, geometry_key(geometry, int(m.type)))
        return index, geometry.colors is not None

    def _look_ids(self, block: MarkerBlock, rows: NDArray[np.int64], tracks: NDArray[np.int64],
                  per_point_colors: NDArray[np.bool_]) -> NDArray[np.int64]:
        looks = np.empty((rows.size, LOOK_WIDTH))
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

    def finish(self, frame_stamps_ns: ArrayLike, *, fixed_frame: str, lookup_many: TransformLookup | None = None
               ) -> MarkerTimeline:
        """The timeline on the given frames (as :func:`build_marker_timeline`); the builder is spent after."""
        stamps = _frame_stamps(frame_stamps_ns)
        self._flush_all()
        with paused_gc():
            return self._finish(stamps, fixed_frame, lookup_many)

    def _finish(self, stamps: NDArray[np.int64], fixed_frame: str, lookup_many: TransformLookup | None
                ) -> MarkerTimeline:
        columns, deletealls = self._log.views(), self._deleteall
        if self.out_of_order:
            columns, deletealls = in_time_order(columns, deletealls)
        identity, t, end, track, geometry, look, tf_stamps = columns
        self._log.release()  # spent: freed with the views below
        self._identity_maps, self._last_identities, self._track_of = {}, {}, self._track_of[:0]
        timeline = MarkerTimeline(frame_stamps_ns=stamps, fixed_frame=fixed_frame, num_events=self.num_events)
        report = self.report
        if identity.size:
            end = version_ends(identity, t, end, deletealls, self._identity_topic, self._identity_ns)
            arrivals = arrival_stamps(stamps)  # the first frame also shows what arrives before the second
            firsts = np.searchsorted(arrivals, t, side="left")
            stops = np.searchsorted(arrivals, end, side="left")
            # a version alive only between two frames, or with nothing to draw, is never shown
            shown = np.flatnonzero((track >= 0) & (geometry >= 0) & (stops > firsts) & (end > t))
            order = shown[np.argsort(track[shown], kind="stable")]
            bounds = np.flatnonzero(np.diff(track[order])) + 1
            tf = TFCache(fixed_frame, lookup_many, report)
            planned: list[tuple[int, TrackFrames, NDArray[np.int64]]] = []
            for rows in np.split(order, bounds) if order.size else []:
                spans = Spans(firsts[rows], stops[rows], geometry[rows], look[rows], tf_stamps[rows])
                tr = int(track[rows[0]])
                looks = look_table(spans, self._looks, self._frame_names)
                frames = fill_frames(spans, self._tracks[tr].topic, looks, tf, stamps)
                used = np.unique(frames[0][frames[0] >= 0])
                if used.size:
                    planned.append((tr, frames, used))
            tables = geometry_tables(self._geometry_store, [used for _, _, used in planned])
            names = collection_names(self._tracks)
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
