"""``sensor_msgs/msg/PointCloud2`` CDR -> :class:`PointCloud` (positions, colours, intensities as numpy arrays).

The cloud's bytes are read through one numpy structured dtype built from its ``fields`` (name, offset, datatype)
with ``itemsize = point_step`` and strides ``(row_step, point_step)``, so padding between fields and between rows
costs nothing and no Python loop runs per point. Semantics follow RViz's PointCloud2 display:

- ``x``, ``y``, ``z`` (any numeric datatype) give the positions, in the header frame; a point with a non-finite
  coordinate (organised clouds mark holes with NaN) is dropped, with its colour and intensity.
- ``rgb`` or ``rgba`` (4 bytes, FLOAT32, UINT32 or INT32: only the bit pattern counts) packs 8-bit channels as
  ``0xAARRGGBB``; ``rgb`` ignores the top byte, ``rgba`` gives alpha.
- ``intensity`` (any numeric datatype) becomes float32.
- ``is_bigendian`` is the byte order of the point data (independent of the CDR encapsulation's).
- The data holds ``height`` rows of ``row_step`` bytes. RViz itself only accepts ``width * height * point_step``
  bytes (it ignores ``row_step``): such clouds are read with rows packed tightly when ``row_step`` disagrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.session.decode.cdr_cursor import CdrCursor

POINT_CLOUD2_TYPE = "sensor_msgs/msg/PointCloud2"

#: PointField datatype codes -> numpy kinds (the byte order is added per cloud)
POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_UNIT = np.arange(256, dtype=np.float32) / np.float32(255.0)  # an 8-bit channel value in 0..1
_TYPE_NAMES = {1: "INT8", 2: "UINT8", 3: "INT16", 4: "UINT16", 5: "INT32", 6: "UINT32", 7: "FLOAT32", 8: "FLOAT64"}


@dataclass(frozen=True)
class PointField:
    """One ``sensor_msgs/PointField``: ``datatype`` is a code 1..8 (INT8..FLOAT64), ``count`` elements of it."""

    name: str
    offset: int
    datatype: int
    count: int


@dataclass(frozen=True)
class PointCloud:
    """The finite points of one cloud.

    Attributes:
        points: (n, 3) float64 metres, in ``frame_id``.
        rgb: (n, 3) float32 in 0..1, or None (no ``rgb``/``rgba`` field).
        alpha: (n,) float32 in 0..1 from an ``rgba`` field, or None.
        intensity: (n,) float32, or None (no ``intensity`` field).
        height, width: the cloud's organisation (``height`` 1: unorganised); ``n <= height * width``.
        fields: every field of the message, in order.
    """

    frame_id: str
    stamp_ns: int
    points: NDArray[np.float64]
    rgb: NDArray[np.float32] | None
    alpha: NDArray[np.float32] | None
    intensity: NDArray[np.float32] | None
    height: int
    width: int
    fields: tuple[PointField, ...]

    def __len__(self) -> int:
        return int(self.points.shape[0])


def evenly_spaced(n: int, limit: int) -> NDArray[np.int64]:
    """Indices of at most ``limit`` of ``n`` items, spaced evenly from the first (all ``n`` when they fit)."""
    if n <= limit:
        return np.arange(n, dtype=np.int64)
    return (np.arange(limit, dtype=np.int64) * n) // limit


def decode_point_cloud2(data: bytes, max_points: int = 0) -> PointCloud:
    """Decode one PointCloud2 CDR message.

    Args:
        max_points: keep at most this many of the finite points, :func:`evenly_spaced` through them (only those
            are converted); 0: all.

    Raises:
        MalformedMessageError: truncated bytes, no x/y/z fields, a field past ``point_step`` or of an unknown
            datatype, an ``rgb``/``rgba`` field that is not 4 bytes, or data whose length fits neither
            ``height * row_step`` nor ``height * width * point_step``.
    """
    cur = CdrCursor(data, POINT_CLOUD2_TYPE)
    frame_id, stamp_ns = cur.header()
    height, width = cur.values("II")
    fields = []
    for _ in range(cur.count(13)):
        name = cur.string()
        offset = cur.u32()
        datatype = cur.u8()
        fields.append(PointField(name, offset, datatype, cur.u32()))
    big_endian = cur.u8() != 0
    point_step, row_step = cur.values("II")
    start, size = cur.blob()
    cur.u8()  # is_dense: whether the cloud has no holes (they are looked for anyway)
    row_step = _check_layout(cur, fields, height, width, point_step, row_step, size)
    by_name: dict[str, PointField] = {}
    for f in fields:
        by_name.setdefault(f.name, f)  # the first field of a name counts, as in RViz
    if not {"x", "y", "z"} <= by_name.keys():
        cur.fail(f"no x, y, z fields (fields: {[f.name for f in fields]})")
    colour = by_name.get("rgba") or by_name.get("rgb")
    if colour is not None and np.dtype(POINT_FIELD_TYPES[colour.datatype]).itemsize != 4:
        cur.fail(f"field {colour.name!r} is {_TYPE_NAMES[colour.datatype]}; packed colours are 4 bytes "
                 "(FLOAT32, UINT32 or INT32)")
    order = ">" if big_endian else "<"
    wanted: dict[str, tuple[str, int]] = {a: (order + POINT_FIELD_TYPES[by_name[a].datatype], by_name[a].offset)
                                          for a in ("x", "y", "z", "intensity") if a in by_name}
    if colour is not None:
        wanted["colour"] = (order + "u4", colour.offset)
    dtype = np.dtype({"names": list(wanted), "formats": [t for t, _ in wanted.values()],
                      "offsets": [o for _, o in wanted.values()], "itemsize": max(point_step, 1)})
    if height * width == 0:
        cloud: NDArray[Any] = np.zeros(0, dtype)
    else:
        cloud = np.ndarray((height, width), dtype, buffer=data, offset=start, strides=(row_step, point_step)).ravel()
    columns = [cloud[axis] for axis in "xyz"]
    finite = np.isfinite(columns[0]) & np.isfinite(columns[1]) & np.isfinite(columns[2])
    rows: slice | NDArray[np.int64] = slice(None) if finite.all() else np.flatnonzero(finite)
    count = finite.size if isinstance(rows, slice) else rows.size
    if 0 < max_points < count:
        picked = evenly_spaced(count, max_points)
        rows, count = (picked if isinstance(rows, slice) else rows[picked]), max_points
    xyz = np.empty((count, 3))
    for axis, column in enumerate(columns):
        xyz[:, axis] = column[rows]
    rgb = alpha = intensity = None
    viewed = isinstance(rows, slice)  # the columns below are views of ``data`` (else already copies)
    if colour is not None:
        packed = cloud["colour"][rows].astype("<u4", copy=viewed)
        channels = packed.view(np.uint8).reshape(-1, 4)  # B, G, R, A of 0xAARRGGBB
        rgb = _UNIT[channels[:, 2::-1]]
        alpha = _UNIT[channels[:, 3]] if colour.name == "rgba" else None
    if "intensity" in wanted:
        intensity = cloud["intensity"][rows].astype(np.float32, copy=viewed)
    return PointCloud(frame_id, stamp_ns, xyz, rgb, alpha, intensity, height, width, tuple(fields))


def _check_layout(cur: CdrCursor, fields: list[PointField], height: int, width: int, point_step: int,
                  row_step: int, size: int) -> int:
    """Fail unless every field fits in ``point_step`` and the data holds the points; returns the row stride to
    read with."""
    for f in fields:
        kind = POINT_FIELD_TYPES.get(f.datatype)
        if kind is None:
            cur.fail(f"field {f.name!r} has datatype {f.datatype}; PointField datatypes are 1 (INT8) .. 8 (FLOAT64)")
        end = f.offset + np.dtype(kind).itemsize * max(f.count, 1)
        if end > point_step:
            cur.fail(f"field {f.name!r} ({_TYPE_NAMES[f.datatype]} x{max(f.count, 1)} at offset {f.offset}) ends at "
                     f"byte {end}, past point_step {point_step}")
    if height * width == 0:
        return row_step
    if row_step >= width * point_step and size == height * row_step:
        return row_step
    if size == height * width * point_step:
        return width * point_step
    cur.fail(f"{size} data bytes fit neither height {height} x row_step {row_step} nor height {height} x width "
             f"{width} x point_step {point_step}")


DECODERS = {POINT_CLOUD2_TYPE: decode_point_cloud2}
