"""The frame stage of marker planning (pure): at ``finish``, the log rows that
:class:`~apollo_blender_core.planning.markers.planner.MarkerTimelineBuilder` kept become, per track, the spans
of frames where each version is shown, its poses in the fixed frame (from TF), and its geometry table."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.model.transforms import pose_matrices
from apollo_blender_core.planning.markers.actions import FOREVER_NS, deleteall_reaches
from apollo_blender_core.planning.markers.model import (
    FloatArray,
    MarkerGeometries,
    MarkerGeometry,
    TrackIdentity,
    TransformLookup,
)
from apollo_blender_core.planning.markers.row_store import GeometryStore, RowStore, mapped_empty
from apollo_blender_core.planning.markers.shapes import Reporter

# a DELETEALL: (log rows before it, log time, topic, namespace or "" for the whole topic)
DeleteAll = tuple[int, int, str, str]
# a look: position 3, orientation 4, scale 3, sRGB colour 4, frame code, frame_locked, per-point colours
LOOK_WIDTH = 17
_WHITE = np.ones(4, np.float32)
# a track on the frames: geometry id and look row per frame (-1: not alive), and per look row the pose (L, 4, 4),
# scale (L, 3) and linear colour (L, 4)
TrackFrames = tuple[NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray, NDArray[np.float32]]


def version_ends(identity: NDArray[np.int64], t: NDArray[np.int64], end: NDArray[np.int64],
                 deletealls: list[DeleteAll], identity_topic: list[str], identity_ns: list[str]
                 ) -> NDArray[np.int64]:
    """Where every version (log row) ends: its lifetime, the next ADD/DELETE of its identity, or a DELETEALL
    between; identity ``i`` is on topic ``identity_topic[i]`` in namespace ``identity_ns[i]``."""
    n = identity.size
    order = np.argsort(identity, kind="stable")
    same = identity[order][1:] == identity[order][:-1]
    next_row = np.full(n, n, np.int64)
    next_row[order[:-1]] = np.where(same, order[1:], n)
    end = np.minimum(end, np.where(next_row < n, t[np.minimum(next_row, n - 1)], FOREVER_NS))
    if deletealls:
        topics = np.array(identity_topic, dtype=object)[identity]
        namespaces = np.array(identity_ns, dtype=object)[identity]
        groups: dict[tuple[str, str], list[tuple[int, int]]] = {}
        for before, log_ns, topic, ns in deletealls:
            groups.setdefault((topic, ns), []).append((before, log_ns))
        seq = np.arange(n)
        for (topic, ns), entries in groups.items():
            rows = np.flatnonzero((topics == topic) & deleteall_reaches(ns, namespaces))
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


def in_time_order(columns: tuple[NDArray[Any], ...], deletealls: list[DeleteAll]
                  ) -> tuple[tuple[NDArray[Any], ...], list[DeleteAll]]:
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
    moved.sort(key=lambda d: d[0])  # positions per topic must increase, as version_ends searches them
    return columns, moved


@dataclass
class Spans:
    """The shown versions of one track (K rows): frame range [first, stop), geometry id, look, TF stamp."""

    firsts: NDArray[np.int64]
    stops: NDArray[np.int64]
    geometry: NDArray[np.int64]
    look: NDArray[np.int64]
    stamps: NDArray[np.int64]


@dataclass
class Looks:
    """The distinct looks of one track (L rows): frame, frame_locked, pose (L, 4, 4), scale (L, 3), linear colour."""

    frame_ids: list[str]
    locked: NDArray[np.bool_]
    T: FloatArray
    scale: FloatArray
    color: NDArray[np.float32]


def fill_frames(spans: Spans, topic: str, looks: Looks, tf: TFCache, frame_stamps: NDArray[np.int64]
                ) -> TrackFrames:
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


class TFCache:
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
        # an unknown frame gives None or NaN (reported by the callers); an exception here is a bug, not hidden
        result = self.lookup_many(self.fixed_frame, frame_id, stamps)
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


def look_table(spans: Spans, looks: RowStore, frame_names: list[str]) -> Looks:
    """The distinct looks of a track's versions, from the ``looks`` store (:data:`LOOK_WIDTH` numbers per look,
    frames coded as positions in ``frame_names``); ``spans.look`` is renumbered to index them."""
    ids, spans.look = np.unique(spans.look, return_inverse=True)
    rows = looks.gather(ids)
    frame_codes = rows[:, 14].astype(np.int64).tolist()
    per_point = rows[:, 16] > 0
    color = srgb_to_linear(rows[:, 10:14])
    color[per_point] = _WHITE
    return Looks(frame_ids=[frame_names[c] for c in frame_codes], locked=rows[:, 15] > 0,
                 T=pose_matrices(rows[:, 0:3], rows[:, 3:7]), scale=rows[:, 7:10], color=color)


def geometry_tables(geometries: GeometryStore, used: list[NDArray[np.int64]]) -> list[MarkerGeometries]:
    """One table per track of its used geometry ids (sorted), copied out of ``geometries``, whose stores are
    emptied slab by slab as they are copied; ``geometries`` is empty after. The tables' memory is committed at once
    (all of it is written, and one commit costs less than a fault per page), so the geometries are held twice while
    the slabs are copied: below Blender's own peak, which holds them as meshes."""
    n_geometries = len(geometries)
    store_of = np.frombuffer(geometries.store_of, np.int32) if n_geometries else np.zeros(0, np.int32)
    row_of = np.frombuffer(geometries.row_of, np.int64) if n_geometries else np.zeros(0, np.int64)
    stores, objects = geometries.stores, geometries.objects
    sizes = np.array([s.shape[0] for s in stores], np.int64)
    strip_stores = np.array([s.strip for s in stores], bool)

    layout = []
    total = 0
    for ids in used:
        of_store = store_of[ids]
        n_points = np.where(of_store >= 0, sizes[np.maximum(of_store, 0)] if sizes.size else 0, 0)
        for j in np.flatnonzero(of_store < 0).tolist():
            n_points[j] = len(objects[int(row_of[ids[j]])].points)
        offsets = np.concatenate([[0], np.cumsum(n_points)]).astype(np.int64)
        layout.append((ids, offsets, total))
        total += int(offsets[-1])
    points = mapped_empty((total, 3), np.float32, populate=True)  # all written, in slab order (scattered)
    # where every geometry goes: the first point's row in ``points`` (-1: unused)
    destination = np.full(n_geometries, -1, np.int64)
    for ids, offsets, base in layout:
        destination[ids] = base + offsets[:-1]
    for store in stores:
        n = store.shape[0]
        # every run of n points of ``points``, by its first point: a geometry goes to one such window
        windows = as_strided(points, (max(total - n + 1, 0), n, 3), (points.strides[0], *points.strides))
        for s, slab in enumerate(store.slabs):
            if slab is None:
                continue
            filled = store.filled(s)
            dest = destination[store.ids[s][:filled]]
            keep = dest >= 0
            if n and keep.all():
                windows[dest] = slab[:filled]
            elif n and keep.any():
                windows[dest[keep]] = slab[:filled][keep]
            store.slabs[s] = None  # freed as soon as copied out
    tables = []
    for ids, offsets, base in layout:
        in_store = store_of[ids] >= 0
        track_objects = {j: objects[int(row_of[ids[j]])] for j in np.flatnonzero(~in_store).tolist()}
        for j, g in track_objects.items():
            points[base + offsets[j] : base + offsets[j + 1]] = g.points
        strips = np.zeros(ids.size, bool)
        strips[in_store] = strip_stores[store_of[ids][in_store]]
        tables.append(_table(points[base : base + offsets[-1]], offsets, strips, track_objects))
    geometries.release()
    return tables


def _table(points: NDArray[np.float32], offsets: NDArray[np.int64], strips: NDArray[np.bool_],
           objects: dict[int, MarkerGeometry]) -> MarkerGeometries:
    """The table of a track's geometries whose points are already in place: line strips from the stores
    (``strips``) keep their edges implicit, the geometries kept as objects (by position) bring theirs."""
    g_count = strips.size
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


def collection_names(builders: Iterable[TrackIdentity]) -> dict[tuple[str, str, int], str]:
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
