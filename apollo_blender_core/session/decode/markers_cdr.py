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
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

from apollo_blender_core.session.decode.marker_columns import (
    Layout,
    Template,
    byte_columns,
    from_template,
    make_template,
    template_run,
    unit_columns,
)
from apollo_blender_core.session.decode.marker_events import (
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
# marker messages of a topic worth decoding together (a run of one layout is one vectorised pass), up to this
# many bytes (a block of about the replay planner's batch size)
DECODE_MESSAGES = 64
DECODE_BYTES = 8 << 20


class PendingMarkers:
    """Marker messages of one topic waiting to be decoded together (see :meth:`MarkerDecoder.decode`)."""

    def __init__(self, topic: str = "") -> None:
        self.topic = topic
        self.datas: list[bytes] = []
        self.log_ns: list[int] = []
        self._bytes = 0

    def add(self, data: bytes, log_ns: int) -> bool:
        """Queue one message; True when :data:`DECODE_MESSAGES` or :data:`DECODE_BYTES` are reached."""
        self.datas.append(data)
        self.log_ns.append(log_ns)
        self._bytes += len(data)
        return len(self.datas) >= DECODE_MESSAGES or self._bytes >= DECODE_BYTES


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



def _parse_marker(data: bytes, pos: int, textured: bool) -> tuple[Marker, Layout]:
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
    layout = Layout(
        start, 4 + ((pos + 1 - 1) & ~3), tuple(lengths), strings, pose_at, points_at, n_points, colors_at, n_colors, pos
    )
    return marker, layout


def _parse_message(data: bytes, is_array: bool, textured: bool) -> tuple[MarkerBlock, Template | None]:
    """Every marker of one message as one block (runs of one layout are decoded vectorised), and the message's
    :class:`Template` when one run of one layout covers all its markers."""
    if len(data) < 8 or data[1] != 1:
        raise ValueError("not little-endian CDR")
    if not is_array:
        marker, layout = _parse_marker(data, 4, textured)
        _check_end(data, layout.embedded + 1)
        return MarkerBlock.from_markers([marker]), make_template(data, textured, (layout,), 1)
    (count,) = _U32.unpack_from(data, 4)
    if count > len(data):
        raise ValueError("marker count larger than the message")
    pos = 8
    pieces: list[MarkerBlock] = []
    singles: list[Marker] = []  # markers parsed one by one and not followed by a run of their layout
    parsed = 0
    end = pos
    whole: tuple[list[Layout], int] | None = None  # the unit and its instances when one run is the message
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
    template = None if whole is None else make_template(data, textured, tuple(whole[0]), whole[1])
    return MarkerBlock.concatenate(pieces), template


def _check_end(data: bytes, end: int) -> None:
    """A layout that fits leaves at most a few padding bytes: a wrong layout (textured or not) leaves more."""
    if len(data) - end >= 16:
        raise ValueError("bytes left after the last marker: another layout")


def _parse_run(data: bytes, unit: list[Layout], left: int, pos: int, end: int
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
    columns = byte_columns([offset for layout in unit for offset in layout.lengths], 4)
    instances: NDArray[np.uint8] = np.ndarray((m, used), np.uint8, data, first, (size, 1))
    same = (instances[:, columns - base] == np.frombuffer(data, np.uint8)[columns]).all(axis=1)
    run = int(m if same.all() else np.argmin(same))
    if run == 0:
        return None, pos, end
    last = unit[-1]
    return unit_columns(data, unit, run + 1, size), last.next_start + run * size, last.embedded + 1 + run * size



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
        self._template: Template | None = None

    @classmethod
    def for_topic(cls, topic: str, msgtype: str, msgdef: str, *, typestore: StoreArg = None,
                  problems: list[str] | None = None) -> MarkerDecoder:
        """The decoder of a bag topic of type ``msgtype`` whose definition is ``msgdef`` ("" when the bag has
        none: ``typestore`` tells the layout)."""
        return cls(topic, is_array=msgtype == MARKER_ARRAY_TYPE, typestore=typestore,
                   textured="texture_resource" in msgdef if msgdef else None, problems=problems)

    def decode(self, datas: Sequence[bytes], log_ns: Sequence[int]) -> list[tuple[int, MarkerBlock]]:
        """One ``(log_ns, block)`` per message that decodes; the others are counted in ``problems`` (one line per
        call). A run of messages in the layout (and with the texts) of the last one decoded is decoded in one
        vectorised pass, its blocks viewing one buffer."""
        out: list[tuple[int, MarkerBlock]] = []
        for i, messages, block in self._runs(datas):
            if messages == 1:
                out.append((int(log_ns[i]), block))
            else:
                out.extend(zip(map(int, log_ns[i : i + messages]), block.split(messages), strict=True))
        return out

    def decode_rows(self, datas: Sequence[bytes], log_ns: Sequence[int]) -> list[tuple[NDArray[np.int64], MarkerBlock]]:
        """As :meth:`decode`, but as ``(log_ns per row, block)`` items, a run of messages in one block."""
        return [(np.repeat(np.asarray(log_ns[i : i + messages], np.int64), len(block) // messages), block)
                for i, messages, block in self._runs(datas)]

    def _runs(self, datas: Sequence[bytes]) -> Iterator[tuple[int, int, MarkerBlock]]:
        """``(first message, message count, block)`` for the messages that decode, in order: a run in the last
        template's layout and texts as one block, any other message alone (one that does not decode is counted
        in ``problems``)."""
        bad, i = 0, 0
        while i < len(datas):
            template = self._template
            run, joined = (0, b"") if template is None else template_run(datas, i, template)
            if template is not None and run > 1:
                yield i, run, unit_columns(joined, template.units, run * template.instances, template.size,
                                           template.texts)
                i += run
                continue
            single = self._decode(datas[i])
            if single is None:
                bad += 1
            else:
                yield i, 1, single
            i += 1
        if bad and self.problems is not None:
            self.problems.append(f"{bad} marker message(s) on {self.topic} could not be decoded: skipped")

    def _decode(self, data: bytes) -> MarkerBlock | None:
        if self._template is not None:
            try:
                block = from_template(data, self._template)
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
