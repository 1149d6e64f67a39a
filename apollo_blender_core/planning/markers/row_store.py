"""Where :class:`~apollo_blender_core.planning.markers.planner.MarkerTimelineBuilder` keeps what it has read: the
log rows in growable columns (:class:`LogColumns`), and every distinct geometry and look in slabs of rows
(:class:`RowStore`, :class:`GeometryStore`)."""

from __future__ import annotations

import mmap
from array import array
from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

from apollo_blender_core.planning.markers.model import FloatArray, MarkerGeometry

# one log row per ADD or DELETE: identity, log time, lifetime end, track (-1: DELETE), geometry id (-1: nothing to
# draw), look id, TF stamp; with the array typecodes of their columns
LOG_FIELDS = ("identity", "log_ns", "end_ns", "track", "geometry", "look", "stamp_ns")
_LOG_CODES = ("i", "q", "q", "i", "q", "i", "q")
_LOG_DTYPES: dict[str, np.dtype[Any]] = {"i": np.dtype(np.int32), "q": np.dtype(np.int64)}


class LogColumns:
    """The log rows in arrival order, in growable columns that numpy views without a copy."""

    def __init__(self) -> None:
        self._columns = tuple(array(code) for code in _LOG_CODES)
        self.rows = 0

    def append(self, *values: NDArray[np.int64]) -> None:
        """Append rows: one array per field of :data:`LOG_FIELDS`, all of one length."""
        for column, code, value in zip(self._columns, _LOG_CODES, values, strict=True):
            column.frombytes(np.ascontiguousarray(value, _LOG_DTYPES[code]).tobytes())
        self.rows += len(values[0])

    def views(self) -> tuple[NDArray[Any], ...]:
        """Every column as an array (views of the columns, valid until :meth:`release`)."""
        return tuple(np.frombuffer(column, _LOG_DTYPES[code]) if self.rows else np.zeros(0, _LOG_DTYPES[code])
                     for column, code in zip(self._columns, _LOG_CODES, strict=True))

    def release(self) -> None:
        """Drop the columns (their memory goes once the views are gone too)."""
        self._columns = tuple(array(code) for code in _LOG_CODES)


class RowStore:
    """Rows of one shape (a geometry's points, or a look's numbers) in slabs, each row with an id.

    Each track's last row is kept beside, so that a row equal to its track's previous one is not stored again: a
    marker republished unchanged costs one row. Slabs grow from a few rows (a store per line-strip length stays
    small) to 16 MB anonymous memory maps (:func:`mapped_empty`), so copying the geometries out at ``finish``, slab
    by slab, never holds them twice.
    """

    SLAB_BYTES = 16 << 20
    FIRST_SLAB_ROWS = 64
    MAPPED_BYTES = 1 << 20  # slabs this large are memory maps

    def __init__(self, shape: tuple[int, ...], dtype: DTypeLike = np.float64, index: int = 0,
                 strip: bool = False) -> None:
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
        where the row repeats it, else new ids from ``next_id`` on (numbered track by track). Returns (ids, next
        free id)."""
        m = tracks.size
        staged = np.ascontiguousarray(rows, self.dtype).reshape(m, -1)  # the only copy of every row
        flat = _row_bytes(staged)
        order = np.argsort(tracks, kind="stable")  # each track's rows together, in their order
        follows = np.ones(m, bool)  # in sorted order: the row follows one of its track
        follows[0] = False
        follows[1:] = tracks[order[1:]] == tracks[order[:-1]]
        previous = np.full(m, -1, np.int64)  # each row's predecessor of its track in this batch (-1: none)
        later = np.flatnonzero(follows)
        previous[order[later]] = order[later - 1]
        slots = self._slots(tracks)
        repeat = np.zeros(m, bool)
        firsts = np.flatnonzero(previous < 0)
        k = firsts.size
        if k < m:
            if firsts[-1] == k - 1 and (previous[k:] == np.arange(m - k)).all():  # each message the same tracks
                repeat[k:] = flat[k:] == flat[:-k]
            else:
                others = np.flatnonzero(previous >= 0)
                repeat[others] = flat[others] == flat[previous[others]]
        seen = self._last_id[slots[firsts]] >= 0
        if seen.any():
            last = self._last[slots[firsts]].reshape(k, -1)
            repeat[firsts] = seen & (flat[firsts] == _row_bytes(last))
        repeat_sorted = repeat[order]
        new = np.flatnonzero(~repeat_sorted)
        ids = np.full(m, -1, np.int64)  # in sorted order
        ids[new] = np.arange(next_id, next_id + new.size)
        seeded = ~follows & repeat_sorted
        ids[seeded] = self._last_id[slots[order[seeded]]]
        # a repeat takes its predecessor's id (the first row of each track always has one, so no track leaks)
        ids = ids[np.maximum.accumulate(np.where(ids >= 0, np.arange(m), 0))]
        ends = np.ones(m, bool)
        ends[:-1] = ~follows[1:]
        tail = order[ends]  # each track's last row
        self._last[slots[tail]] = staged[tail].reshape(-1, *self.shape)
        self._last_id[slots[tail]] = ids[ends]
        if new.size:
            self._append(staged, order[new], ids[new])
        out = np.empty(m, np.int64)
        out[order] = ids
        return out, next_id + new.size

    def _append(self, staged: NDArray[Any], pick: NDArray[np.int64], ids: NDArray[np.int64]) -> None:
        """Store the rows ``pick`` of ``staged`` (rows flattened) with their ``ids``, copied once into the slabs."""
        done = 0
        while done < pick.size:
            if not self.slabs or self.count == self.starts[-1] + len(self.ids[-1]):
                self._new_slab()
            at = self.count - self.starts[-1]
            take = min(pick.size - done, len(self.ids[-1]) - at)
            slab = self.slabs[-1]
            assert slab is not None
            np.take(staged, pick[done : done + take], axis=0, out=slab.reshape(slab.shape[0], -1)[at : at + take],
                    mode="clip")  # (indices in range; "raise" would buffer the output)
            self.ids[-1][at : at + take] = ids[done : done + take]
            self.count += take
            done += take

    def _new_slab(self) -> None:
        rows = min(self.slab_rows, self.FIRST_SLAB_ROWS if not self.ids else 4 * len(self.ids[-1]))
        size = rows * self.dtype.itemsize * int(np.prod(self.shape))
        slab = mapped_empty((rows, *self.shape), self.dtype, populate=True) if size >= self.MAPPED_BYTES else np.empty(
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



def _row_bytes(rows: NDArray[Any]) -> NDArray[Any]:
    """(m,) each row of the contiguous ``rows`` (m, w) as one opaque value: equal values are bitwise equal rows,
    as a content hash would compare them (NaN equals NaN, -0.0 differs from 0.0), found by memcmp."""
    size = rows.shape[1] * rows.dtype.itemsize
    return rows.view(f"V{size}")[:, 0] if size else np.zeros(rows.shape[0], np.int8)


def mapped_empty(shape: tuple[int, ...], dtype: DTypeLike, *, populate: bool = False) -> NDArray[Any]:
    """An uninitialised array in an anonymous memory map: its pages are committed one by one as they are written
    (numpy asks for 2 MB huge pages on large arrays, which scattered writes would commit whole), or all at once
    when ``populate`` (for an array that is written in full: a fault per page costs more than the copy into it),
    and go back to the system as soon as the array is freed."""
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if size == 0:
        return np.empty(shape, dtype)
    flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | (getattr(mmap, "MAP_POPULATE", 0) if populate else 0)
    return np.frombuffer(mmap.mmap(-1, size, flags=flags), dtype).reshape(shape)



class GeometryStore:
    """Every distinct geometry by id: points taken as they are go to a :class:`RowStore` per (line strip, point
    count); any other geometry (arrows, triangles, text, ...) is kept as a :class:`MarkerGeometry` object."""

    def __init__(self) -> None:
        self.stores: list[RowStore] = []
        self.store_of = array("i")  # per geometry id: index in ``stores``, or -1 for an object
        self.row_of = array("q")  # row in that store, or index in ``objects``
        self.objects: list[MarkerGeometry] = []
        self._point_stores: dict[tuple[bool, int], RowStore] = {}
        self._object_keys: dict[tuple[int, bytes], int] = {}

    def __len__(self) -> int:
        return len(self.store_of)

    def add_points(self, strip: bool, tracks: NDArray[np.int64], points: FloatArray) -> NDArray[np.int64]:
        """Ids of geometries ``points (m, n, 3)`` of ``tracks (m,)`` (line strips when ``strip``); a geometry equal
        to its track's previous one keeps its id."""
        n = points.shape[1]
        store = self._point_stores.get((strip, n))
        if store is None:
            store = self._point_stores[strip, n] = RowStore((n, 3), np.float32, len(self.stores), strip)
            self.stores.append(store)
        first_row, next_id = store.count, len(self.store_of)
        ids, end_id = store.add(tracks, points, next_id)
        if end_id > next_id:
            self.store_of.frombytes(np.full(end_id - next_id, store.index, np.int32).tobytes())
            self.row_of.frombytes(np.arange(first_row, first_row + end_id - next_id, dtype=np.int64).tobytes())
        return ids

    def add_object(self, track: int, geometry: MarkerGeometry, key: bytes) -> int:
        """The id of ``geometry`` of ``track``, whose content hash is ``key`` (the same id for the same content)."""
        index = self._object_keys.get((track, key))
        if index is None:
            index = self._object_keys[track, key] = len(self.store_of)
            geometry.points = np.array(geometry.points, np.float64)
            self.store_of.append(-1)
            self.row_of.append(len(self.objects))
            self.objects.append(geometry)
        return index

    def release(self) -> None:
        """Forget every geometry (once they are copied out)."""
        self.stores, self.objects = [], []
        self.store_of, self.row_of = array("i"), array("q")
        self._point_stores, self._object_keys = {}, {}
