"""A bounds-checked sequential reader of one CDR message, shared by the display decoders (point clouds, scans,
maps, poses, images, trajectories).

ROS 2 messages are XCDR1: a 4-byte encapsulation header (``00 01`` little endian, ``00 00`` big endian, two option
bytes), then the fields in order, each primitive aligned to its size (at most 8) counting from the byte after the
header; strings are a uint32 length (NUL included) and the bytes; sequences a uint32 count and the items.

Every read checks the bounds first, so a truncated or garbled message raises :class:`MalformedMessageError` that
says what is wrong, never an ``IndexError`` or ``struct.error``.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any, Literal, NoReturn

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import SessionError


class MalformedMessageError(SessionError):
    """Bytes that do not hold a valid message of the type they are decoded as."""


@lru_cache(maxsize=64)
def _struct(fmt: str) -> struct.Struct:
    return struct.Struct(fmt)


class CdrCursor:
    """Reads the fields of one CDR message in order (``msgtype`` names the type in errors)."""

    __slots__ = ("data", "msgtype", "order", "pos")
    order: Literal["<", ">"]

    def __init__(self, data: bytes, msgtype: str) -> None:
        self.data = data
        self.msgtype = msgtype
        if len(data) < 4:
            self.fail(f"{len(data)} bytes cannot hold a CDR message (the encapsulation header alone is 4)")
        if data[0] != 0 or data[1] not in (0, 1):
            self.fail(f"encapsulation {bytes(data[:2]).hex()} is not plain CDR (0001 little or 0000 big endian)")
        self.order = "<" if data[1] == 1 else ">"
        self.pos = 4

    def fail(self, problem: str) -> NoReturn:
        raise MalformedMessageError(f"malformed {self.msgtype}: {problem}")

    def take(self, size: int, align: int) -> int:
        """Offset of the next ``size`` bytes (after aligning to ``align``); moves past them."""
        start = 4 + ((self.pos - 4 + align - 1) & -align)
        if start + size > len(self.data):
            self.fail(f"truncated: {size} bytes needed at byte {start}, but the message ends at {len(self.data)}")
        self.pos = start + size
        return start

    def values(self, fmt: str) -> tuple[Any, ...]:
        """Consecutive primitives of one struct format of equal item sizes (``"7d"``, ``"II"``)."""
        packer = _struct(self.order + fmt)
        return packer.unpack_from(self.data, self.take(packer.size, _struct(fmt[-1]).size))

    def u8(self) -> int:
        return int(self.data[self.take(1, 1)])

    def u32(self) -> int:
        value: int = self.values("I")[0]
        return value

    def f64(self) -> float:
        value: float = self.values("d")[0]
        return value

    def count(self, item_size: int) -> int:
        """A sequence length, checked against the bytes left (``item_size``: the least bytes one item takes)."""
        n = self.u32()
        if n * max(item_size, 1) > len(self.data) - self.pos:
            self.fail(f"truncated: a sequence of {n} items at byte {self.pos - 4} runs past the end at byte "
                      f"{len(self.data)}")
        return n

    def string(self) -> str:
        n = self.count(1)
        start = self.take(n, 1)
        raw = self.data[start : start + n]
        if n and raw[-1] != 0:
            self.fail(f"the string at byte {start} is not NUL-terminated")
        try:
            return bytes(raw[:-1]).decode() if n else ""
        except UnicodeDecodeError:
            self.fail(f"the string at byte {start} is not UTF-8")

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.count(4))]

    def blob(self) -> tuple[int, int]:
        """A ``uint8[]``: (offset of its first byte, its length); the bytes stay in :attr:`data`."""
        n = self.count(1)
        return self.take(n, 1), n

    def array(self, dtype: str, n: int, as_type: str | None = None) -> NDArray[Any]:
        """``n`` primitives of numpy type ``dtype`` (``"f8"``, ``"f4"``, ...), as one native-order copy (of type
        ``as_type`` when given)."""
        item = np.dtype(dtype)
        if n == 0:  # an empty sequence has no elements to align
            return np.zeros(0, as_type or item)
        start = self.take(item.itemsize * n, item.itemsize)
        with np.errstate(invalid="ignore"):  # signalling NaNs convert quietly; the display rule judges the values
            return np.frombuffer(self.data, item.newbyteorder(self.order), n, start).astype(as_type or item)

    def sequence(self, dtype: str, width: int = 1, as_type: str | None = None) -> NDArray[Any]:
        """A sequence of ``width``-wide rows of ``dtype``: ``(n,)`` when ``width`` is 1, else ``(n, width)``
        (converted to ``as_type`` when given)."""
        n = self.count(np.dtype(dtype).itemsize * width)
        values = self.array(dtype, n * width, as_type)
        return values if width == 1 else values.reshape(n, width)

    def skip(self, item_size: int, align: int = 8) -> None:
        """Step over a sequence of ``item_size``-byte items whose primitives align to ``align``."""
        n = self.count(item_size)
        if n:
            self.take(n * item_size, align)

    def stamp_ns(self) -> int:
        """A ``builtin_interfaces/Time`` or ``Duration`` (int32 sec, uint32 nanosec) in nanoseconds."""
        sec, nanosec = self.values("iI")
        return int(sec) * 1_000_000_000 + int(nanosec)

    def header(self) -> tuple[str, int]:
        """A ``std_msgs/Header``: (frame id without a leading slash, as tf2 names frames; stamp in ns)."""
        stamp = self.stamp_ns()
        return self.string().lstrip("/"), stamp

    def poses(self, n: int) -> NDArray[np.float64]:
        """``n`` consecutive ``geometry_msgs/Pose`` (or ``Transform``): (n, 7) position/translation, xyzw."""
        return self.array("f8", 7 * n).reshape(n, 7)
