"""Markers as numpy: :class:`Marker` (one ``visualization_msgs/Marker``), :class:`MarkerEvent` (a marker as it
arrived), :class:`MarkerBlock` (the markers of one message as columns, what the replay planner reads) and
:class:`MarkerEvents` (a session's events, kept as blocks until they are used).

The CDR decoding that fills them lives in :mod:`.markers_cdr`.
"""

from __future__ import annotations

import contextlib
import gc
import itertools
from collections import UserList
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

MARKER_TYPE = "visualization_msgs/msg/Marker"
MARKER_ARRAY_TYPE = "visualization_msgs/msg/MarkerArray"

# Marker.type and Marker.action values
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
CUBE_LIST, SPHERE_LIST, POINTS, TEXT_VIEW_FACING, MESH_RESOURCE, TRIANGLE_LIST = 6, 7, 8, 9, 10, 11
ADD, MODIFY, DELETE, DELETEALL = 0, 0, 2, 3

#: points of a block's rows: (k, n, 3) float64 when every row has n points, else one (n_i, 3) array per row
PointRows = NDArray[np.float64] | list[NDArray[np.float64]]
#: per-point colours of a block's rows: (k, c, 4) float32 or one (c_i, 4) array per row
ColorRows = NDArray[np.float32] | list[NDArray[np.float32]]


class MarkerLike(Protocol):
    """Anything with :class:`Marker`'s attributes (numpy arrays or sequences), e.g. a test's or a planner's
    marker."""

    @property
    def frame_id(self) -> str: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def ns(self) -> str: ...
    @property
    def id(self) -> int: ...
    @property
    def type(self) -> int: ...
    @property
    def action(self) -> int: ...
    @property
    def position(self) -> ArrayLike: ...
    @property
    def orientation(self) -> ArrayLike: ...
    @property
    def scale(self) -> ArrayLike: ...
    @property
    def color(self) -> ArrayLike: ...
    @property
    def lifetime_ns(self) -> int: ...
    @property
    def frame_locked(self) -> bool: ...
    @property
    def points(self) -> ArrayLike: ...
    @property
    def colors(self) -> ArrayLike: ...
    @property
    def text(self) -> str: ...
    @property
    def mesh_resource(self) -> str: ...


NO_POINTS = np.zeros((0, 3))
NO_COLORS = np.zeros((0, 4), dtype=np.float32)
NO_POINTS.flags.writeable = False
NO_COLORS.flags.writeable = False


@dataclass(slots=True)
class Marker:
    """``visualization_msgs/Marker`` with numpy arrays (ROS units: metres, sRGB colours in [0, 1]).

    ``position`` (3,), ``orientation`` (4,) xyzw, ``scale`` (3,) float64; ``color`` (4,) float32 RGBA;
    ``points`` (n, 3) float64; ``colors`` (n, 4) float32 (empty when the marker has one colour). Arrays decoded
    from a bag are read-only views into the message bytes: copy before changing them.
    """

    frame_id: str = ""
    stamp_ns: int = 0
    ns: str = ""
    id: int = 0
    type: int = 0
    action: int = 0
    position: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    orientation: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    scale: NDArray[np.float64] = field(default_factory=lambda: np.ones(3))
    color: NDArray[np.float32] = field(default_factory=lambda: np.ones(4, dtype=np.float32))
    lifetime_ns: int = 0
    frame_locked: bool = False
    points: NDArray[np.float64] = field(default_factory=lambda: NO_POINTS)
    colors: NDArray[np.float32] = field(default_factory=lambda: NO_COLORS)
    text: str = ""
    mesh_resource: str = ""
    mesh_use_embedded_materials: bool = False


@dataclass(slots=True)
class MarkerEvent:
    """One marker as it arrived: ``log_time_ns`` (the bag's timeline), the ``topic`` and the marker."""

    log_time_ns: int
    topic: str
    marker: Marker


@dataclass(slots=True)
class MarkerBlock:
    """``k`` markers of one message as columns, in message order: what the replay planner reads in bulk.

    ``pose`` (k, 10) float64 is position, orientation xyzw and scale; ``color`` (k, 4) float32. ``points`` is
    (k, n, 3) float64 when every row has ``n`` points, else a list of (n_i, 3) arrays; ``colors`` likewise (k, c, 4)
    float32 or a list. The other columns are (k,) arrays or lists of str.
    """

    frame_ids: list[str]
    stamps_ns: NDArray[np.int64]
    ns: list[str]
    ids: NDArray[np.int64]
    types: NDArray[np.int64]
    actions: NDArray[np.int64]
    pose: NDArray[np.float64]
    color: NDArray[np.float32]
    lifetime_ns: NDArray[np.int64]
    frame_locked: NDArray[np.bool_]
    points: PointRows
    colors: ColorRows
    texts: list[str]
    mesh_resources: list[str]
    embedded: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.ns)

    def point_counts(self) -> NDArray[np.int64]:
        """(k,) number of points of each row."""
        if isinstance(self.points, np.ndarray):
            return np.full(len(self), self.points.shape[1], np.int64)
        return np.array([len(p) for p in self.points], np.int64)

    def color_counts(self) -> NDArray[np.int64]:
        """(k,) number of per-point colours of each row."""
        if isinstance(self.colors, np.ndarray):
            return np.full(len(self), self.colors.shape[1], np.int64)
        return np.array([len(c) for c in self.colors], np.int64)

    def row(self, i: int) -> Marker:
        """Row ``i`` as a :class:`Marker` (its arrays view the block's)."""
        pose = self.pose[i]
        return Marker(self.frame_ids[i], int(self.stamps_ns[i]), self.ns[i], int(self.ids[i]), int(self.types[i]),
                      int(self.actions[i]), pose[0:3], pose[3:7], pose[7:10], self.color[i],
                      int(self.lifetime_ns[i]), bool(self.frame_locked[i]), self.points[i], self.colors[i],
                      self.texts[i], self.mesh_resources[i], bool(self.embedded[i]))

    def markers(self) -> list[Marker]:
        """Every row as a :class:`Marker`, in order."""
        pose = self.pose
        # zip over the arrays yields row views at C speed: cheaper than indexing each array per marker
        return list(map(Marker, self.frame_ids, self.stamps_ns.tolist(), self.ns, self.ids.tolist(),
                        self.types.tolist(), self.actions.tolist(), pose[:, 0:3], pose[:, 3:7], pose[:, 7:10],
                        self.color, self.lifetime_ns.tolist(), self.frame_locked.tolist(), self.points,
                        self.colors, self.texts, self.mesh_resources, self.embedded.tolist()))

    def split(self, parts: int) -> list[MarkerBlock]:
        """The rows as ``parts`` blocks of equal length, in order (their columns view this block's)."""
        n = len(self) // parts
        return [MarkerBlock(*(getattr(self, name)[i * n : (i + 1) * n] for name in MarkerBlock.__slots__))
                for i in range(parts)]

    @classmethod
    def from_markers(cls, markers: Sequence[MarkerLike]) -> MarkerBlock:
        """Columns of any marker objects with :class:`Marker`'s attributes (numpy arrays or sequences)."""
        points = [_as_rows(m.points, 3, np.float64) for m in markers]
        colors = [_as_rows(m.colors, 4, np.float32) for m in markers]
        return cls(
            [str(m.frame_id).lstrip("/") for m in markers],
            np.array([int(m.stamp_ns) for m in markers], np.int64),
            [str(m.ns) for m in markers],
            np.array([int(m.id) for m in markers], np.int64),
            np.array([int(m.type) for m in markers], np.int64),
            np.array([int(m.action) for m in markers], np.int64),
            np.array([np.concatenate([_as_rows(m.position, 3, np.float64)[0], _as_rows(m.orientation, 4,
                      np.float64)[0], _as_rows(m.scale, 3, np.float64)[0]]) for m in markers],
                     np.float64).reshape(-1, 10),
            np.array([_as_rows(m.color, 4, np.float32)[0] for m in markers], np.float32).reshape(-1, 4),
            np.array([int(m.lifetime_ns) for m in markers], np.int64),
            np.array([bool(m.frame_locked) for m in markers], bool),
            _stacked(points, 3, np.float64),
            _stacked(colors, 4, np.float32),
            [str(m.text) for m in markers],
            [str(m.mesh_resource) for m in markers],
            np.array([bool(getattr(m, "mesh_use_embedded_materials", False)) for m in markers], bool),
        )

    @classmethod
    def concatenate(cls, blocks: Sequence[MarkerBlock]) -> MarkerBlock:
        """One block of every row of ``blocks``, in order."""
        if len(blocks) == 1:
            return blocks[0]
        return cls(
            [f for b in blocks for f in b.frame_ids], np.concatenate([b.stamps_ns for b in blocks]),
            [n for b in blocks for n in b.ns], np.concatenate([b.ids for b in blocks]),
            np.concatenate([b.types for b in blocks]), np.concatenate([b.actions for b in blocks]),
            np.concatenate([b.pose for b in blocks]), np.concatenate([b.color for b in blocks]),
            np.concatenate([b.lifetime_ns for b in blocks]), np.concatenate([b.frame_locked for b in blocks]),
            _joined([b.points for b in blocks], 3, np.float64), _joined([b.colors for b in blocks], 4, np.float32),
            [t for b in blocks for t in b.texts], [m for b in blocks for m in b.mesh_resources],
            np.concatenate([b.embedded for b in blocks]),
        )


class MarkerEvents(UserList[MarkerEvent]):
    """A list of :class:`MarkerEvent` that may start as the blocks a reader decoded (:meth:`from_blocks`): its
    length is known at once, and the events are made the first time the list itself is used (then it is an
    ordinary list, of the same events each time)."""

    def __init__(self, initlist: Iterable[MarkerEvent] | None = None) -> None:
        self._blocks: list[tuple[int, str, MarkerBlock]] = []
        self._count = 0
        self._events: list[MarkerEvent] | None = None
        super().__init__(initlist)

    @classmethod
    def from_blocks(cls, blocks: list[tuple[int, str, MarkerBlock]]) -> MarkerEvents:
        """The events of ``(log_ns, topic, block)`` entries, in their order (rows in block order)."""
        events = cls()
        events._blocks, events._count, events._events = blocks, sum(len(b) for _, _, b in blocks), None
        return events

    @property  # type: ignore[override]
    def data(self) -> list[MarkerEvent]:
        if self._events is None:
            self._events, self._blocks = marker_events(self._blocks), []
        return self._events

    @data.setter
    def data(self, events: list[MarkerEvent]) -> None:
        self._events, self._blocks = events, []

    def __len__(self) -> int:
        return self._count if self._events is None else len(self._events)


def marker_events(blocks: Iterable[tuple[int, str, MarkerBlock]]) -> list[MarkerEvent]:
    """One :class:`MarkerEvent` per row of ``(log_ns, topic, block)`` entries, in order."""
    events: list[MarkerEvent] = []
    with paused_gc():
        for log_ns, topic, block in blocks:
            markers = block.markers()
            events.extend(map(MarkerEvent, itertools.repeat(log_ns, len(markers)), itertools.repeat(topic), markers))
    return events


def _as_rows(values: ArrayLike | None, width: int, dtype: type[np.floating[Any]]) -> NDArray[Any]:
    if type(values) is np.ndarray and values.dtype == dtype and values.ndim == 2:
        return values
    return np.asarray(values if values is not None else (), dtype=dtype).reshape(-1, width)


def _joined(parts: list[Any], width: int, dtype: type[np.floating[Any]]) -> Any:
    """The rows of several blocks' ``points`` (or ``colors``) as one column: stacked arrays stay one array when
    they agree on the row length."""
    if all(type(p) is np.ndarray for p in parts) and len({p.shape[1] for p in parts}) == 1:
        return np.concatenate(parts)
    return _stacked([row for p in parts for row in p], width, dtype)


def _stacked(rows: list[NDArray[Any]], width: int, dtype: type[np.floating[Any]]) -> Any:
    """(k, n, width) when every row has ``n`` entries, else the list itself."""
    if not rows:
        return np.zeros((0, 0, width), dtype)
    n = len(rows[0])
    if all(len(r) == n for r in rows):
        return np.stack(rows) if n else np.zeros((len(rows), 0, width), dtype)
    return rows


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector: millions of small marker objects (none in a cycle) would make it
    rescan the heap again and again."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def marker_from_message(m: Any) -> Marker:
    """A :class:`Marker` from a rosbags (or rclpy) Marker message object."""
    p, o, s, c = m.pose.position, m.pose.orientation, m.scale, m.color
    points = np.array([[q.x, q.y, q.z] for q in m.points], dtype=np.float64).reshape(-1, 3)
    colors = np.array([[q.r, q.g, q.b, q.a] for q in m.colors], dtype=np.float32).reshape(-1, 4)
    return Marker(
        str(m.header.frame_id).lstrip("/"),
        int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec),
        str(m.ns),
        int(m.id),
        int(m.type),
        int(m.action),
        np.array([p.x, p.y, p.z], dtype=np.float64),
        np.array([o.x, o.y, o.z, o.w], dtype=np.float64),
        np.array([s.x, s.y, s.z], dtype=np.float64),
        np.array([c.r, c.g, c.b, c.a], dtype=np.float32),
        int(m.lifetime.sec) * 1_000_000_000 + int(m.lifetime.nanosec),
        bool(m.frame_locked),
        points,
        colors,
        str(m.text),
        str(m.mesh_resource),
        bool(m.mesh_use_embedded_materials),
    )
