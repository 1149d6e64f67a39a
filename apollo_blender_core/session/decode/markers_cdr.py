"""Fast decoding of ``visualization_msgs/msg/Marker`` and ``MarkerArray`` CDR into numpy-backed :class:`Marker`.

One pass of ``struct`` over the bytes per marker; ``points``/``colors`` and the pose are ``np.frombuffer`` views
into the message (read-only, no copy), so a 30 Hz MarkerArray of 100 LINE_STRIPs x 50 points costs a few
microseconds per marker instead of rosbags' object-per-point deserialisation.

Two layouts exist: Humble and later add ``texture_resource``, ``texture``, ``uv_coordinates`` (before ``text``) and
``mesh_file`` (before ``mesh_use_embedded_materials``); Foxy/Galactic and ROS 1 (converted) have none of them.
The layout comes from the bag's definition; if it does not fit, the other one and then rosbags are tried.
"""

from __future__ import annotations

import contextlib
import gc
import itertools
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

from apollo_blender_core.session.decode.typestores import StoreArg, default_store, resolve_store

MARKER_TYPE = "visualization_msgs/msg/Marker"
MARKER_ARRAY_TYPE = "visualization_msgs/msg/MarkerArray"

# Marker.type and Marker.action values
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
CUBE_LIST, SPHERE_LIST, POINTS, TEXT_VIEW_FACING, MESH_RESOURCE, TRIANGLE_LIST = 6, 7, 8, 9, 10, 11
ADD, MODIFY, DELETE, DELETEALL = 0, 0, 2, 3

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_IDS = struct.Struct("<iii")
_LIFE = struct.Struct("<iIB")

_NO_POINTS = np.zeros((0, 3))
_NO_COLORS = np.zeros((0, 4), dtype=np.float32)
_NO_POINTS.flags.writeable = False
_NO_COLORS.flags.writeable = False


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
    points: NDArray[np.float64] = field(default_factory=lambda: _NO_POINTS)
    colors: NDArray[np.float32] = field(default_factory=lambda: _NO_COLORS)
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
    points: Any
    colors: Any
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

    @classmethod
    def from_markers(cls, markers: Sequence[Any]) -> MarkerBlock:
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
        points = [p for b in blocks for p in b.points]
        colors = [c for b in blocks for c in b.colors]
        return cls(
            [f for b in blocks for f in b.frame_ids], np.concatenate([b.stamps_ns for b in blocks]),
            [n for b in blocks for n in b.ns], np.concatenate([b.ids for b in blocks]),
            np.concatenate([b.types for b in blocks]), np.concatenate([b.actions for b in blocks]),
            np.concatenate([b.pose for b in blocks]), np.concatenate([b.color for b in blocks]),
            np.concatenate([b.lifetime_ns for b in blocks]), np.concatenate([b.frame_locked for b in blocks]),
            _stacked(points, 3, np.float64), _stacked(colors, 4, np.float32),
            [t for b in blocks for t in b.texts], [m for b in blocks for m in b.mesh_resources],
            np.concatenate([b.embedded for b in blocks]),
        )


def _as_rows(values: Any, width: int, dtype: Any) -> NDArray[Any]:
    if type(values) is np.ndarray and values.dtype == dtype and values.ndim == 2:
        return values
    return np.asarray(values if values is not None else (), dtype=dtype).reshape(-1, width)


def _stacked(rows: list[NDArray[Any]], width: int, dtype: Any) -> Any:
    """(k, n, width) when every row has ``n`` entries, else the list itself."""
    if not rows:
        return np.zeros((0, 0, width), dtype)
    n = len(rows[0])
    if all(len(r) == n for r in rows):
        return np.stack(rows) if n else np.zeros((len(rows), 0, width), dtype)
    return rows


def _string(data: bytes, pos: int, lengths: list[int] | None = None) -> tuple[str, int, int]:
    """Read a CDR string at ``pos`` (aligned to 4 first): (text, offset of its first byte, position after it);
    the offset of its length field is appended to ``lengths``."""
    pos = 4 + ((pos - 1) & ~3)
    (n,) = _U32.unpack_from(data, pos)
    if lengths is not None:
        lengths.append(pos)
    pos += 4
    end = pos + n
    if end > len(data):
        raise ValueError("string runs past the end")
    return (data[pos : end - 1].decode() if n else ""), pos, end


def _rows(
    data: bytes, pos: int, lengths: list[int], dtype: str, width: int, what: str, empty: NDArray[Any]
) -> tuple[NDArray[Any], int, int]:
    """Read a CDR sequence of ``width``-wide numeric rows at ``pos`` (count aligned to 4, rows to their item size):
    (rows (n, width) viewing ``data`` or ``empty`` when n is 0, offset of the first row, position after them); the
    offset of the count is appended to ``lengths``."""
    pos = 4 + ((pos - 1) & ~3)
    (n,) = _U32.unpack_from(data, pos)
    lengths.append(pos)
    pos += 4
    if not n:
        return empty, pos, pos
    item = np.dtype(dtype).itemsize
    if item == 8:
        pos = 4 + ((pos - 4 + 7) & ~7)
    end = pos + item * width * n
    if end > len(data):
        raise ValueError(f"{what} run past the end")
    return np.frombuffer(data, dtype, width * n, pos).reshape(n, width), pos, end


def _skip_bytes(data: bytes, pos: int, lengths: list[int]) -> int:
    pos = 4 + ((pos - 1) & ~3)
    (n,) = _U32.unpack_from(data, pos)
    lengths.append(pos)
    return pos + 4 + int(n)


@dataclass(frozen=True)
class _Layout:
    """Where one marker's fields lie in the message (absolute byte offsets)."""

    start: int
    next_start: int  # where the following marker would start (end aligned to 4)
    lengths: tuple[int, ...]  # offsets of every length/count field: equal values mean an equal layout
    strings: tuple[tuple[int, int], ...]  # (offset, byte count without NUL) of frame_id, ns, text, mesh_resource
    pose: int  # 10 float64: position, orientation, scale; then color 4 float32, lifetime, frame_locked
    points: int
    n_points: int
    colors: int
    n_colors: int
    embedded: int


def _parse_marker(data: bytes, pos: int, textured: bool) -> tuple[Marker, _Layout]:
    """Decode one Marker starting at ``pos`` (before alignment); returns it and its layout."""
    pos = 4 + ((pos - 1) & ~3)
    start = pos
    lengths: list[int] = []
    sec, nsec = _STAMP.unpack_from(data, pos)
    frame_id, frame_at, pos = _string(data, pos + 8, lengths)
    ns, ns_at, pos = _string(data, pos, lengths)
    pos = 4 + ((pos - 1) & ~3)
    mid, mtype, action = _IDS.unpack_from(data, pos)
    pose_at = pos = 4 + ((pos + 12 - 4 + 7) & ~7)  # pose is 8-aligned
    if pos + 105 > len(data):
        raise ValueError("marker runs past the end")
    pose_scale = np.frombuffer(data, "<f8", 10, pos)
    color = np.frombuffer(data, "<f4", 4, pos + 80)
    life_sec, life_nsec, frame_locked = _LIFE.unpack_from(data, pos + 96)
    pos += 105
    points, points_at, pos = _rows(data, pos, lengths, "<f8", 3, "points", _NO_POINTS)
    colors, colors_at, pos = _rows(data, pos, lengths, "<f4", 4, "colors", _NO_COLORS)
    n_points, n_colors = len(points), len(colors)
    if textured:
        _, _, pos = _string(data, pos, lengths)  # texture_resource
        pos = 4 + ((pos - 1) & ~3)  # texture: sensor_msgs/CompressedImage (header, format, data)
        _, _, pos = _string(data, pos + 8, lengths)
        _, _, pos = _string(data, pos, lengths)
        pos = _skip_bytes(data, pos, lengths)
        pos = 4 + ((pos - 1) & ~3)  # uv_coordinates: (u, v) float32 pairs
        (n_uv,) = _U32.unpack_from(data, pos)
        lengths.append(pos)
        pos += 4 + 8 * n_uv
    text, text_at, pos = _string(data, pos, lengths)
    mesh_resource, mesh_at, pos = _string(data, pos, lengths)
    if textured:
        _, _, pos = _string(data, pos, lengths)  # mesh_file.filename
        pos = _skip_bytes(data, pos, lengths)  # mesh_file.data
    if pos >= len(data):
        raise ValueError("marker runs past the end")
    embedded = data[pos]
    if frame_locked > 1 or embedded > 1:
        raise ValueError("marker does not fit the layout")
    marker = Marker(
        frame_id.lstrip("/"),
        sec * 1_000_000_000 + nsec,
        ns,
        mid,
        mtype,
        action,
        pose_scale[0:3],
        pose_scale[3:7],
        pose_scale[7:10],
        color,
        life_sec * 1_000_000_000 + life_nsec,
        bool(frame_locked),
        points,
        colors,
        text,
        mesh_resource,
        bool(embedded),
    )
    strings = (
        (frame_at, len(frame_id.encode())),
        (ns_at, len(ns.encode())),
        (text_at, len(text.encode())),
        (mesh_at, len(mesh_resource.encode())),
    )
    layout = _Layout(
        start, 4 + ((pos + 1 - 1) & ~3), tuple(lengths), strings, pose_at, points_at, n_points, colors_at, n_colors, pos
    )
    return marker, layout


def _parse_message(data: bytes, is_array: bool, textured: bool) -> MarkerBlock:
    """Every marker of one message as one block (runs of one layout are decoded vectorised)."""
    if len(data) < 8 or data[1] != 1:
        raise ValueError("not little-endian CDR")
    if not is_array:
        marker, layout = _parse_marker(data, 4, textured)
        _check_end(data, layout.embedded + 1)
        return MarkerBlock.from_markers([marker])
    (count,) = _U32.unpack_from(data, 4)
    if count > len(data):
        raise ValueError("marker count larger than the message")
    pos = 8
    pieces: list[MarkerBlock] = []
    singles: list[Marker] = []  # markers parsed one by one and not followed by a run of their layout
    parsed = 0
    end = pos
    while parsed < count:
        marker, layout = _parse_marker(data, pos, textured)
        unit_markers = [marker]
        parsed += 1
        pos, end = layout.next_start, layout.embedded + 1
        left = count - parsed
        if left < 4:
            singles.extend(unit_markers)
            continue
        unit = [layout]
        if (layout.next_start - layout.start) % 8:  # float64 alignment alternates: repeat in pairs of markers
            marker, second = _parse_marker(data, pos, textured)
            unit_markers.append(marker)
            parsed += 1
            pos, end = second.next_start, second.embedded + 1
            unit.append(second)
            left -= 1
            if (second.next_start - layout.start) % 8:
                singles.extend(unit_markers)
                continue
        run, pos, end = _parse_run(data, unit, left, pos, end)
        if run is None:
            singles.extend(unit_markers)
            continue
        if singles:
            pieces.append(MarkerBlock.from_markers(singles))
            singles = []
        pieces.append(run)
        parsed += len(run) - len(unit)
    _check_end(data, end)
    if singles:
        pieces.append(MarkerBlock.from_markers(singles))
    if not pieces:
        return MarkerBlock.from_markers([])
    return MarkerBlock.concatenate(pieces)


def _check_end(data: bytes, end: int) -> None:
    """A layout that fits leaves at most a few padding bytes: a wrong layout (textured or not) leaves more."""
    if len(data) - end >= 16:
        raise ValueError("bytes left after the last marker: another layout")


def _parse_run(data: bytes, unit: list[_Layout], left: int, pos: int, end: int
               ) -> tuple[MarkerBlock | None, int, int]:
    """The just-parsed ``unit`` and the markers after it that repeat its layout with a constant stride, as one
    block decoded vectorised.

    ``unit`` is 1 or 2 just-parsed markers whose size is a multiple of 8 bytes, so that markers one unit further on
    have the same alignment. Returns (the block, or None when no marker repeats the unit; next position; end of the
    last marker).
    """
    size = unit[-1].next_start - unit[0].start
    first = unit[0].start + size  # the instance after the parsed one
    used = unit[-1].embedded + 1 - unit[0].start  # the last instance of a message may lack the trailing padding
    m = min(left // len(unit), (len(data) - first - used) // size + 1)
    if m <= 0:
        return None, pos, end
    if first + m * size > len(data):
        data = data + bytes(first + m * size - len(data))
    block = np.frombuffer(data, np.uint8, m * size, first).reshape(m, size)
    base = unit[0].start
    # every length/count field equal to the parsed marker's -> the same layout, one comparison for all of them
    offsets = np.array([offset for layout in unit for offset in layout.lengths], dtype=np.intp)
    columns = ((offsets - base)[:, None] + np.arange(4)).ravel()
    reference = np.frombuffer(data, np.uint8, size, base)[columns]
    same = (block[:, columns] == reference).all(axis=1)
    run = int(m if same.all() else np.argmin(same))
    if run == 0:
        return None, pos, end
    rows = np.frombuffer(data, np.uint8, (run + 1) * size, base).reshape(run + 1, size)  # the unit included
    if len(unit) == 1:
        out = _columns(data, rows, unit[0], base)
    else:  # row i holds the i-th pair: interleave the two layouts' markers back into array order
        out = _interleave(_columns(data, rows, unit[0], base), _columns(data, rows, unit[1], base))
    last = unit[-1]
    return out, last.next_start + run * size, last.embedded + 1 + run * size


def _interleave(a: MarkerBlock, b: MarkerBlock) -> MarkerBlock:
    """Rows a0, b0, a1, b1, ... (two blocks of equal length)."""
    def mix(x: Any, y: Any) -> Any:
        if isinstance(x, list):
            out_list = [None] * (len(x) + len(y))
            out_list[0::2], out_list[1::2] = x, y
            return out_list
        if x.shape[1:] != y.shape[1:]:  # different point counts: ragged rows
            return mix(list(x), list(y))
        out = np.empty((x.shape[0] + y.shape[0], *x.shape[1:]), x.dtype)
        out[0::2], out[1::2] = x, y
        return out
    return MarkerBlock(*(mix(getattr(a, name), getattr(b, name)) for name in MarkerBlock.__slots__))


def _columns(data: bytes, block: NDArray[np.uint8], layout: _Layout, base: int) -> MarkerBlock:
    """The markers of ``block`` (one per row, following ``layout``; offsets relative to ``base``) as columns."""
    k = block.shape[0]
    r = layout.start - base
    head = block[:, r : r + 8].copy().view("<i4")
    stamps = head[:, 0].astype(np.int64) * 1_000_000_000 + head[:, 1].view("<u4").astype(np.int64)
    texts = []
    for i, (offset, n) in enumerate(layout.strings):
        a = offset - base
        column = block[:, a : a + n]
        if (column == np.frombuffer(data, np.uint8, n, offset)).all():
            text = data[offset : offset + n].decode()
            texts.append([text.lstrip("/") if i == 0 else text] * k)
        else:
            texts.append([bytes(row).decode().lstrip("/") if i == 0 else bytes(row).decode() for row in column])
    frames = texts[0]  # frame ids without a leading slash (tf2 names)
    p = layout.pose - base
    ids_offset = _ids_offset(layout)
    ids = block[:, ids_offset - base : ids_offset - base + 12].copy().view("<i4").astype(np.int64)
    pose = block[:, p : p + 80].copy().view("<f8")
    color = block[:, p + 80 : p + 96].copy().view("<f4")
    life = block[:, p + 96 : p + 104].copy().view("<i4")
    lifetime = life[:, 0].astype(np.int64) * 1_000_000_000 + life[:, 1].view("<u4").astype(np.int64)
    locked = block[:, p + 104].astype(bool)
    embedded = block[:, layout.embedded - base].astype(bool)
    if layout.n_points:
        a = layout.points - base
        points = block[:, a : a + 24 * layout.n_points].copy().view("<f8").reshape(k, layout.n_points, 3)
    else:
        points = np.zeros((k, 0, 3))
    if layout.n_colors:
        a = layout.colors - base
        colors = block[:, a : a + 16 * layout.n_colors].copy().view("<f4").reshape(k, layout.n_colors, 4)
    else:
        colors = np.zeros((k, 0, 4), np.float32)
    return MarkerBlock(frames, stamps, texts[1], ids[:, 0], ids[:, 1], ids[:, 2], pose, color, lifetime, locked,
                       points, colors, texts[2], texts[3], embedded)


def _ids_offset(layout: _Layout) -> int:
    """id/type/action sit right after ns, aligned to 4."""
    ns_at, ns_n = layout.strings[1]
    return 4 + ((ns_at + ns_n + 1 - 1) & ~3)


def textured_layout(typestore: Typestore | None, msgtype: str = MARKER_TYPE) -> bool:
    """Whether ``typestore``'s Marker has Humble's texture/mesh_file fields (True when unknown)."""
    if typestore is None or MARKER_TYPE not in typestore.fielddefs:
        return True
    return any(name == "texture_resource" for name, _ in typestore.fielddefs[MARKER_TYPE][1])


def decode_marker_messages(
    topic: str,
    datas: Sequence[bytes],
    log_ns: Sequence[int],
    *,
    is_array: bool,
    typestore: StoreArg = None,
    textured: bool | None = None,
    problems: list[str] | None = None,
) -> list[MarkerEvent]:
    """Decode raw Marker (or MarkerArray) CDR messages into events; an array becomes one event per marker, all at
    its log time. Messages that cannot be decoded are skipped and counted in ``problems``.

    Args:
        typestore: for the rosbags fallback (or a function returning it, called only when needed).
        textured: whether the bag's Marker has Humble's texture fields; None: ask ``typestore``.
    """
    events: list[MarkerEvent] = []
    with paused_gc():
        for log, block in decode_marker_blocks(topic, datas, log_ns, is_array=is_array, typestore=typestore,
                                               textured=textured, problems=problems):
            markers = block.markers()
            events.extend(map(MarkerEvent, itertools.repeat(log, len(markers)), itertools.repeat(topic), markers))
    return events


def decode_marker_blocks(
    topic: str,
    datas: Sequence[bytes],
    log_ns: Sequence[int],
    *,
    is_array: bool,
    typestore: StoreArg = None,
    textured: bool | None = None,
    problems: list[str] | None = None,
) -> list[tuple[int, MarkerBlock]]:
    """As :func:`decode_marker_messages`, but one ``(log_ns, MarkerBlock)`` per message: no object per marker."""
    if textured is None:
        textured = textured_layout(resolve_store(typestore))
    out: list[tuple[int, MarkerBlock]] = []
    bad = 0
    for data, log in zip(datas, log_ns, strict=True):
        try:
            block = _parse_message(data, is_array, textured)
        except (ValueError, struct.error, UnicodeDecodeError):
            try:
                block = _parse_message(data, is_array, not textured)
                textured = not textured  # the bag's definition was wrong about the layout: keep the one that fits
            except (ValueError, struct.error, UnicodeDecodeError):
                fallback = _fallback(data, is_array, resolve_store(typestore))
                if fallback is None:
                    bad += 1
                    continue
                block = MarkerBlock.from_markers(fallback)
        out.append((int(log), block))
    if bad and problems is not None:
        problems.append(f"{bad} marker message(s) on {topic} could not be decoded: skipped")
    return out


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


def _fallback(data: bytes, is_array: bool, typestore: Typestore | None) -> list[Marker] | None:
    if typestore is None:
        typestore = default_store()
    try:
        msg: Any = typestore.deserialize_cdr(data, MARKER_ARRAY_TYPE if is_array else MARKER_TYPE)
    except Exception:  # rosbags raises SerdeError, struct.error or IndexError on bad bytes
        return None
    return [marker_from_message(m) for m in (msg.markers if is_array else [msg])]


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
