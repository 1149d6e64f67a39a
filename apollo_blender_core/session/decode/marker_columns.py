"""Markers of a known byte layout as numpy columns: where one marker's fields lie (:class:`Layout`), the columns of
repeated markers read through strided views (:func:`unit_columns`), and the :class:`Template` of a MarkerArray
whose markers repeat one layout, against which further messages, one or many at once, are checked in bulk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.session.decode.marker_events import MarkerBlock

Buffer = bytes | NDArray[np.uint8]  # message bytes: as read, or several messages' markers joined


@dataclass(frozen=True)
class Layout:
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



def byte_columns(offsets: list[int], width: int) -> NDArray[np.intp]:
    """Every byte of the ``width``-byte fields at ``offsets``."""
    return (np.array(offsets, np.intp)[:, None] + np.arange(width)).ravel()


def unit_columns(data: Buffer, unit: Sequence[Layout], k: int, size: int,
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


def _columns(data: Buffer, k: int, stride: int, layout: Layout, texts: list[str] | None = None) -> MarkerBlock:
    """The ``k`` markers that follow ``layout`` every ``stride`` bytes from ``layout.start`` on, as columns
    (points and colours view ``data``, the rest are copies); ``texts``: their frame id, ns, text and mesh resource
    when known to be the same in every row."""
    def column(offset: int, dtype: str, *shape: int) -> NDArray[Any]:
        item = np.dtype(dtype).itemsize
        steps = (stride, *(item * math.prod(shape[i + 1 :]) for i in range(len(shape))))
        return np.ndarray((k, *shape), dtype, data, offset, steps)

    strings = []
    for i, (offset, n) in enumerate(layout.strings):
        if texts is not None:
            strings.append([texts[i]] * k)
            continue
        rows = column(offset, "u1", n)
        if n == 0 or (rows == rows[0]).all():
            text = bytes(data[offset : offset + n]).decode()
            strings.append([text.lstrip("/") if i == 0 else text] * k)
        else:
            strings.append([bytes(row).decode().lstrip("/") if i == 0 else bytes(row).decode() for row in rows])
    p = layout.pose
    stamps = (column(layout.start, "<i4", 1)[:, 0].astype(np.int64) * 1_000_000_000
              + column(layout.start + 4, "<u4", 1)[:, 0])
    ids = column(_ids_offset(layout), "<i4", 3).astype(np.int64)
    lifetime = column(p + 96, "<i4", 1)[:, 0].astype(np.int64) * 1_000_000_000 + column(p + 100, "<u4", 1)[:, 0]
    points: NDArray[np.float64] = column(layout.points, "<f8", layout.n_points, 3)
    colors: NDArray[np.float32] = column(layout.colors, "<f4", layout.n_colors, 4)
    return MarkerBlock(strings[0], stamps, strings[1], ids[:, 0], ids[:, 1], ids[:, 2], column(p, "<f8", 10).copy(),
                       column(p + 80, "<f4", 4).copy(), lifetime, column(p + 104, "u1", 1)[:, 0].astype(bool),
                       points, colors, strings[2], strings[3],
                       column(layout.embedded, "u1", 1)[:, 0].astype(bool))


def _ids_offset(layout: Layout) -> int:
    """id/type/action sit right after ns, aligned to 4."""
    ns_at, ns_n = layout.strings[1]
    return 4 + ((ns_at + ns_n + 1 - 1) & ~3)


@dataclass(frozen=True)
class Template:
    """The layout of a message whose markers are ``instances`` repeats of one unit (1 or 2 markers), ``size``
    bytes apart from ``units[0].start`` on. Another message of the same length, the same ``head`` and the same
    bytes in every length/count field has the same layout, so it is decoded in one vectorised pass without parsing
    a marker; so is a run of such messages, their markers joined."""

    length: int
    textured: bool
    units: tuple[Layout, ...]
    instances: int
    size: int
    head: bytes  # the bytes before the first marker: encapsulation (and array count)
    length_words: NDArray[np.intp]  # every length/count field of the markers, in 4-byte words
    length_reference: NDArray[np.uint32]
    flag_bytes: NDArray[np.intp]  # the unit's frame_locked and mesh_use_embedded_materials bytes
    text_bytes: NDArray[np.intp]  # every string byte
    text_reference: NDArray[np.uint8]
    texts: tuple[list[str], ...]  # per unit marker: frame id (no leading slash), ns, text, mesh resource

    @property
    def markers_end(self) -> int:
        """Where a marker after the last would start (the markers are ``units[0].start`` to here, and the message
        may end up to 3 bytes before)."""
        return self.units[0].start + self.instances * self.size


def make_template(data: bytes, textured: bool, units: tuple[Layout, ...], instances: int) -> Template:
    """The template of ``data``."""
    size = units[-1].next_start - units[0].start
    repeats = size * np.arange(instances, dtype=np.intp)[:, None]
    lengths = np.array([offset for layout in units for offset in layout.lengths], np.intp)  # CDR: 4-aligned
    length_words = ((lengths + repeats) // 4).ravel()
    strings = [(offset, n) for layout in units for offset, n in layout.strings if n]
    text_bytes = np.concatenate([np.zeros(0, np.intp)] + [np.arange(offset, offset + n) for offset, n in strings])
    text_bytes = (text_bytes + repeats).ravel()
    texts = tuple([data[offset : offset + n].decode() for offset, n in layout.strings] for layout in units)
    for strings_of_unit in texts:
        strings_of_unit[0] = strings_of_unit[0].lstrip("/")
    flags = [at for layout in units for at in (layout.pose + 104, layout.embedded)]
    start = units[0].start
    words, u8 = _views(data, 1, min(start + instances * size, len(data)), len(data))
    return Template(len(data), textured, units, instances, size, data[:start], length_words,
                    words[0, length_words], np.array(flags, np.intp), text_bytes, u8[0, text_bytes], texts)


def _views(buf: Buffer, messages: int, length: int, stride: int) -> tuple[NDArray[np.uint32], NDArray[np.uint8]]:
    """``messages`` rows of ``length`` bytes, ``stride`` bytes apart in ``buf``, as 4-byte words and as bytes."""
    words: NDArray[np.uint32] = np.ndarray((messages, length // 4), "<u4", buf, 0, (stride, 4))
    return words, np.ndarray((messages, length), np.uint8, buf, 0, (stride, 1))


def from_template(data: bytes, template: Template) -> MarkerBlock | None:
    """The markers of ``data`` when it has ``template``'s layout, else None."""
    if len(data) != template.length or not data.startswith(template.head):
        return None
    fits, same_texts = fitting(data, 1, len(data), template)
    if not fits[0]:
        return None
    return unit_columns(data, template.units, template.instances, template.size,
                        template.texts if same_texts[0] else None)


def fitting(buf: Buffer, messages: int, stride: int, template: Template) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """For ``messages`` rows ``stride`` bytes apart in ``buf``, each laid out as a message of ``template`` up to its
    last marker (the head is not looked at): which have the template's layout, and which its texts too."""
    words, u8 = _views(buf, messages, min(template.markers_end, template.length), stride)
    fits = (words[:, template.length_words] == template.length_reference).all(axis=1)
    fits &= u8[:, template.flag_bytes].max(axis=1, initial=0) <= 1
    return fits, fits & (u8[:, template.text_bytes] == template.text_reference).all(axis=1)


def template_run(datas: Sequence[bytes], start: int, template: Template) -> tuple[int, Buffer]:
    """How many messages from ``datas[start]`` on have ``template``'s layout and texts, and (when more than one)
    the markers of those messages joined, as the markers of one message of that many instances would lie (copied
    once, into one buffer)."""
    end = start
    while end < len(datas) and len(datas[end]) == template.length and datas[end].startswith(template.head):
        end += 1
    if end - start < 2 or not fitting(datas[start], 1, template.length, template)[1][0]:
        return 0, b""  # (the first one alone is checked first: changing texts are not copied again)
    first, last = template.units[0].start, min(template.markers_end, template.length)
    stride = template.markers_end - first  # each message's markers take a whole number of units
    joined = np.empty(first + (end - start) * stride, np.uint8)
    joined[:first] = np.frombuffer(template.head, np.uint8)
    joined[first:].reshape(end - start, stride)[:, last - first :] = 0
    out = joined.data
    for at, data in zip(range(first, joined.size, stride), datas[start:end], strict=True):
        out[at : at + last - first] = memoryview(data)[first:last]
    joined.setflags(write=False)  # (as message bytes are)
    _, same = fitting(joined, end - start, stride, template)
    return (end - start if same.all() else int(same.argmin())), joined
