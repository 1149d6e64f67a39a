"""Fast decoding of ``visualization_msgs/msg/Marker`` and ``MarkerArray`` CDR into numpy-backed :class:`Marker`.

One pass of ``struct`` over the bytes per marker; ``points``/``colors`` and the pose are ``np.frombuffer`` views
into the message (read-only, no copy), so a 30 Hz MarkerArray of 100 LINE_STRIPs x 50 points costs a few
microseconds per marker instead of rosbags' object-per-point deserialisation.

Two layouts exist: Humble and later add ``texture_resource``, ``texture``, ``uv_coordinates`` (before ``text``) and
``mesh_file`` (before ``mesh_use_embedded_materials``); Foxy/Galactic and ROS 1 (converted) have none of them.
The layout comes from the bag's definition; if it does not fit, the other one and then rosbags are tried.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

from apollo_blender_core.session.decode.markers import (
    MARKER_ARRAY_TYPE,
    MARKER_TYPE,
    NO_COLORS,
    NO_POINTS,
    Marker,
    MarkerBlock,
    MarkerEvent,
    marker_events,
    marker_from_message,
)
from apollo_blender_core.session.decode.typestores import StoreArg, decode_errors, default_store, resolve_store

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_IDS = struct.Struct("<iii")
_LIFE = struct.Struct("<iIB")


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
    points, points_at, pos = _rows(data, pos, lengths, "<f8", 3, "points", NO_POINTS)
    colors, colors_at, pos = _rows(data, pos, lengths, "<f4", 4, "colors", NO_COLORS)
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


def _parse_message(data: bytes, is_array: bool, textured: bool) -> tuple[MarkerBlock, _Template | None]:
    """Every marker of one message as one block (runs of one layout are decoded vectorised), and the message's
    :class:`_Template` when one run of one layout covers all its markers."""
    if len(data) < 8 or data[1] != 1:
        raise ValueError("not little-endian CDR")
    if not is_array:
        marker, layout = _parse_marker(data, 4, textured)
        _check_end(data, layout.embedded + 1)
        return MarkerBlock.from_markers([marker]), _template(data, textured, (layout,), 1, 4)
    (count,) = _U32.unpack_from(data, 4)
    if count > len(data):
        raise ValueError("marker count larger than the message")
    pos = 8
    pieces: list[MarkerBlock] = []
    singles: list[Marker] = []  # markers parsed one by one and not followed by a run of their layout
    parsed = 0
    end = pos
    whole: tuple[list[_Layout], int] | None = None  # the unit and its instances when one run is the message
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
        if not pieces and parsed + len(run) - len(unit) == count:
            whole = unit, len(run) // len(unit)
        pieces.append(run)
        parsed += len(run) - len(unit)
    _check_end(data, end)
    if singles:
        pieces.append(MarkerBlock.from_markers(singles))
    if not pieces:
        return MarkerBlock.from_markers([]), None
    template = None if whole is None else _template(data, textured, tuple(whole[0]), whole[1], 8)
    return MarkerBlock.concatenate(pieces), template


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
    base = unit[0].start
    first = base + size  # the instance after the parsed one
    used = unit[-1].embedded + 1 - base  # the last instance of a message may lack the trailing padding
    m = min(left // len(unit), (len(data) - first - used) // size + 1)
    if m <= 0:
        return None, pos, end
    # every length/count field equal to the parsed marker's -> the same layout, one comparison for all of them
    columns = _byte_columns([offset for layout in unit for offset in layout.lengths], 4)
    instances: NDArray[np.uint8] = np.ndarray((m, used), np.uint8, data, first, (size, 1))
    same = (instances[:, columns - base] == np.frombuffer(data, np.uint8)[columns]).all(axis=1)
    run = int(m if same.all() else np.argmin(same))
    if run == 0:
        return None, pos, end
    last = unit[-1]
    return _unit_columns(data, unit, run + 1, size), last.next_start + run * size, last.embedded + 1 + run * size


def _byte_columns(offsets: list[int], width: int) -> NDArray[np.intp]:
    """Every byte of the ``width``-byte fields at ``offsets``."""
    return (np.array(offsets, np.intp)[:, None] + np.arange(width)).ravel()


def _unit_columns(data: bytes, unit: Sequence[_Layout], k: int, size: int,
                  texts: Sequence[list[str]] | None = None) -> MarkerBlock:
    """``k`` instances, ``size`` bytes apart, of ``unit`` (1 or 2 markers) as one block in message order."""
    if len(unit) == 1:
        return _columns(data, k, size, unit[0], None if texts is None else texts[0])
    # row i holds the i-th pair: interleave the two layouts' markers back into array order
    return _interleave(*(_columns(data, k, size, layout, None if texts is None else texts[i])
                         for i, layout in enumerate(unit)))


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


def _columns(data: bytes, k: int, stride: int, layout: _Layout, texts: list[str] | None = None) -> MarkerBlock:
    """The ``k`` markers that follow ``layout`` every ``stride`` bytes from ``layout.start`` on, as columns
    (copies, none viewing ``data``); ``texts``: their frame id, ns, text and mesh resource when known to be the
    same in every row."""
    def column(offset: int, dtype: str, width: int = 1) -> NDArray[Any]:
        return np.ndarray((k, width), dtype, data, offset, (stride, np.dtype(dtype).itemsize))

    strings = []
    for i, (offset, n) in enumerate(layout.strings):
        if texts is not None:
            strings.append([texts[i]] * k)
            continue
        rows = column(offset, "u1", n)
        if n == 0 or (rows == rows[0]).all():
            text = data[offset : offset + n].decode()
            strings.append([text.lstrip("/") if i == 0 else text] * k)
        else:
            strings.append([bytes(row).decode().lstrip("/") if i == 0 else bytes(row).decode() for row in rows])
    p = layout.pose
    stamps = column(layout.start, "<i4")[:, 0].astype(np.int64) * 1_000_000_000 + column(layout.start + 4, "<u4")[:, 0]
    ids = column(_ids_offset(layout), "<i4", 3).astype(np.int64)
    lifetime = column(p + 96, "<i4")[:, 0].astype(np.int64) * 1_000_000_000 + column(p + 100, "<u4")[:, 0]
    points: NDArray[np.float64] = np.ndarray((k, layout.n_points, 3), "<f8", data, layout.points, (stride, 24, 8))
    colors: NDArray[np.float32] = np.ndarray((k, layout.n_colors, 4), "<f4", data, layout.colors, (stride, 16, 4))
    return MarkerBlock(strings[0], stamps, strings[1], ids[:, 0], ids[:, 1], ids[:, 2], column(p, "<f8", 10).copy(),
                       column(p + 80, "<f4", 4).copy(), lifetime, column(p + 104, "u1")[:, 0].astype(bool),
                       points, colors, strings[2], strings[3],
                       column(layout.embedded, "u1")[:, 0].astype(bool))


def _ids_offset(layout: _Layout) -> int:
    """id/type/action sit right after ns, aligned to 4."""
    ns_at, ns_n = layout.strings[1]
    return 4 + ((ns_at + ns_n + 1 - 1) & ~3)


@dataclass(frozen=True)
class _Template:
    """The layout of a message whose markers are ``instances`` repeats of one unit (1 or 2 markers), ``size``
    bytes apart. Another message of the same length and the same bytes in every length/count field has the same
    layout, so it is decoded in one vectorised pass without parsing a marker."""

    length: int
    textured: bool
    units: tuple[_Layout, ...]
    instances: int
    size: int
    layout_bytes: NDArray[np.intp]  # every length/count byte (and the encapsulation and array count)
    layout_reference: NDArray[np.uint8]
    flag_bytes: NDArray[np.intp]  # the unit's frame_locked and mesh_use_embedded_materials bytes
    text_bytes: NDArray[np.intp]  # every string byte
    text_reference: NDArray[np.uint8]
    texts: tuple[list[str], ...]  # per unit marker: frame id (no leading slash), ns, text, mesh resource


def _template(data: bytes, textured: bool, units: tuple[_Layout, ...], instances: int, head: int) -> _Template:
    """The template of ``data`` (``head``: bytes before the first marker, encapsulation and array count)."""
    size = units[-1].next_start - units[0].start
    repeats = size * np.arange(instances, dtype=np.intp)[:, None]
    lengths = _byte_columns([offset for layout in units for offset in layout.lengths], 4)
    layout_bytes = np.concatenate([np.arange(head, dtype=np.intp), (lengths + repeats).ravel()])
    strings = [(offset, n) for layout in units for offset, n in layout.strings if n]
    text_bytes = np.concatenate([np.zeros(0, np.intp)] + [np.arange(offset, offset + n) for offset, n in strings])
    text_bytes = (text_bytes + repeats).ravel()
    u8 = np.frombuffer(data, np.uint8)
    texts = tuple([data[offset : offset + n].decode() for offset, n in layout.strings] for layout in units)
    for strings_of_unit in texts:
        strings_of_unit[0] = strings_of_unit[0].lstrip("/")
    flags = [at for layout in units for at in (layout.pose + 104, layout.embedded)]
    return _Template(len(data), textured, units, instances, size, layout_bytes, u8[layout_bytes],
                     np.array(flags, np.intp), text_bytes, u8[text_bytes], texts)


def _from_template(data: bytes, template: _Template) -> MarkerBlock | None:
    """The markers of ``data`` when it has ``template``'s layout, else None."""
    if len(data) != template.length:
        return None
    u8 = np.frombuffer(data, np.uint8)
    if not np.array_equal(u8[template.layout_bytes], template.layout_reference) or u8[template.flag_bytes].max() > 1:
        return None
    same_texts = np.array_equal(u8[template.text_bytes], template.text_reference)
    return _unit_columns(data, template.units, template.instances, template.size,
                         template.texts if same_texts else None)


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
    blocks = decode_marker_blocks(topic, datas, log_ns, is_array=is_array, typestore=typestore, textured=textured,
                                  problems=problems)
    return marker_events((log, topic, block) for log, block in blocks)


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
    decoder = MarkerDecoder(topic, is_array=is_array, typestore=typestore, textured=textured, problems=problems)
    return decoder.decode(datas, log_ns)


class MarkerDecoder:
    """Decodes the Marker (or MarkerArray) messages of one topic, call after call, into :class:`MarkerBlock` s.

    It remembers the layout of the last message it decoded in one vectorised run: a publisher repeating the same
    array (same strings and point counts, new numbers) gets each further message decoded without parsing a
    marker. Arguments as :func:`decode_marker_messages`.
    """

    def __init__(self, topic: str, *, is_array: bool, typestore: StoreArg = None, textured: bool | None = None,
                 problems: list[str] | None = None) -> None:
        self.topic, self.is_array, self.problems = topic, is_array, problems
        self._typestore = typestore
        self._textured = textured
        self._template: _Template | None = None

    @classmethod
    def for_topic(cls, topic: str, msgtype: str, msgdef: str, *, typestore: StoreArg = None,
                  problems: list[str] | None = None) -> MarkerDecoder:
        """The decoder of a bag topic of type ``msgtype`` whose definition is ``msgdef`` ("" when the bag has
        none: ``typestore`` tells the layout)."""
        return cls(topic, is_array=msgtype == MARKER_ARRAY_TYPE, typestore=typestore,
                   textured="texture_resource" in msgdef if msgdef else None, problems=problems)

    def decode(self, datas: Sequence[bytes], log_ns: Sequence[int]) -> list[tuple[int, MarkerBlock]]:
        """One ``(log_ns, block)`` per message that decodes; the others are counted in ``problems`` (one line per
        call)."""
        out: list[tuple[int, MarkerBlock]] = []
        bad = 0
        for data, log in zip(datas, log_ns, strict=True):
            block = self._decode(data)
            if block is None:
                bad += 1
            else:
                out.append((int(log), block))
        if bad and self.problems is not None:
            self.problems.append(f"{bad} marker message(s) on {self.topic} could not be decoded: skipped")
        return out

    def _decode(self, data: bytes) -> MarkerBlock | None:
        if self._template is not None:
            try:
                block = _from_template(data, self._template)
            except UnicodeDecodeError:
                block = None
            if block is not None:
                return block
        if self._textured is None:
            self._textured = textured_layout(resolve_store(self._typestore))
        for textured in (self._textured, not self._textured):
            try:
                block, template = _parse_message(data, self.is_array, textured)
            except (ValueError, struct.error, UnicodeDecodeError):
                continue
            self._textured = textured  # the bag's definition was wrong about the layout: keep the one that fits
            if template is not None:
                self._template = template
            return block
        fallback = _fallback(data, self.is_array, resolve_store(self._typestore))
        return None if fallback is None else MarkerBlock.from_markers(fallback)


def _fallback(data: bytes, is_array: bool, typestore: Typestore | None) -> list[Marker] | None:
    if typestore is None:
        typestore = default_store()
    try:
        msg: Any = typestore.deserialize_cdr(data, MARKER_ARRAY_TYPE if is_array else MARKER_TYPE)
    except decode_errors():
        return None
    return [marker_from_message(m) for m in (msg.markers if is_array else [msg])]
