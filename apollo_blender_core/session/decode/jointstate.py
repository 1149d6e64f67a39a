"""Vectorised decoding of ``sensor_msgs/msg/JointState`` CDR and the merged :class:`JointTrajectory`.

A JointState stream repeats one byte layout: the same frame id and joint names, so the same byte offsets for the
stamp and the positions. Messages are grouped by length and by the bytes that fix the layout (frame id and the
name list); each group is one ``(k, length)`` uint8 array whose stamp and position columns are read with
``np.ndarray.view``. Anything else (big-endian CDR, inconsistent counts) goes through rosbags' per-message
``deserialize_cdr``.

CDR layout (little endian, offsets after the 4-byte encapsulation header, 8-byte alignment for float64):
``int32 sec, uint32 nanosec, string frame_id, string[] name, float64[] position, float64[] velocity,
float64[] effort``.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

from apollo_blender_core.session.decode.cdr_groups import byte_rows, layout_rounds, length_groups
from apollo_blender_core.session.decode.typestores import StoreArg, decode_errors, default_store, resolve_store

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
_U32 = struct.Struct("<I")


@dataclass(frozen=True)
class JointTrajectory:
    """Joint positions over time, merged by joint name from every JointState source.

    Attributes:
        stamps_ns: (T,) int64, log time of each message (the bag's timeline, same clock as ``Session.start_ns``).
        names: the N joint names, in order of first appearance.
        positions: (T, N) float64 radians/metres; each row holds every joint's latest known value at that time
            (forward-filled across sources), NaN where a joint has not been published yet.
        header_stamps_ns: (T,) int64, ``header.stamp`` of each message (0 where the publisher left it unset).
        topics: (T,) the index into ``source_topics`` of the topic each row came from.
        source_topics: the JointState topics merged.
    """

    stamps_ns: NDArray[np.int64]
    names: list[str]
    positions: NDArray[np.float64]
    header_stamps_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    topics: NDArray[np.int32] = field(default_factory=lambda: np.zeros(0, np.int32))
    source_topics: list[str] = field(default_factory=list)

    @classmethod
    def empty(cls) -> JointTrajectory:
        return cls(np.zeros(0, np.int64), [], np.zeros((0, 0)), np.zeros(0, np.int64), np.zeros(0, np.int32), [])

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])

    def column(self, name: str) -> NDArray[np.float64]:
        """(T,) positions of one joint.

        Raises:
            KeyError: the joint was never published; the message lists the known names.
        """
        try:
            return self.positions[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"joint {name!r} is not in the trajectory; known joints: {self.names}") from None


@dataclass
class JointStateBatch:
    """Messages of one layout: ``log_ns``/``header_ns`` (k,) int64, ``positions`` (k, n) float64."""

    names: tuple[str, ...]
    log_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64]
    positions: NDArray[np.float64]


@dataclass(frozen=True)
class _Layout:
    key_end: int  # bytes [12:key_end] (frame id + names) fix the layout
    names: tuple[str, ...]
    count_offsets: tuple[int, int, int]
    counts: tuple[int, int, int]
    position_offset: int


def _parse_layout(data: bytes) -> _Layout | None:
    """Offsets of one little-endian JointState message, or None when it is not one we can vectorise."""
    if len(data) < 24 or data[1] != 1:  # encapsulation: 0x0001 = CDR little endian
        return None
    try:
        pos = 12
        (flen,) = _U32.unpack_from(data, pos)
        pos += 4 + flen
        pos = 4 + ((pos - 4 + 3) & ~3)
        (n_names,) = _U32.unpack_from(data, pos)
        pos += 4
        if n_names > len(data):
            return None
        names = []
        for _ in range(n_names):
            pos = 4 + ((pos - 4 + 3) & ~3)
            (slen,) = _U32.unpack_from(data, pos)
            if slen == 0 or pos + 4 + slen > len(data):
                return None
            names.append(data[pos + 4 : pos + 3 + slen].decode())
            pos += 4 + slen
        key_end = pos
        count_offsets = []
        counts = []
        position_offset = 0
        for i in range(3):
            pos = 4 + ((pos - 4 + 3) & ~3)
            (n,) = _U32.unpack_from(data, pos)
            count_offsets.append(pos)
            counts.append(n)
            pos += 4
            if n:
                pos = 4 + ((pos - 4 + 7) & ~7)
                if i == 0:
                    position_offset = pos
                pos += 8 * n
        if pos > len(data):
            return None
    except (struct.error, UnicodeDecodeError):
        return None
    return _Layout(key_end, tuple(names), (count_offsets[0], count_offsets[1], count_offsets[2]),
                   (counts[0], counts[1], counts[2]), position_offset)


def decode_joint_states(
    datas: Sequence[bytes],
    log_ns: NDArray[np.int64],
    *,
    typestore: StoreArg = None,
    problems: list[str] | None = None,
    topic: str = "",
) -> list[JointStateBatch]:
    """Decode raw JointState CDR messages into batches of one layout each.

    Args:
        datas: the k raw CDR messages.
        log_ns: (k,) int64 log times.
        typestore: for the per-message fallback (rosbags' ROS 2 store when None).
        problems: appended to for messages that cannot be decoded (they are skipped).
        topic: named in problems.

    Returns:
        batches; messages without positions (velocity-only) are dropped.
    """
    log_ns = np.asarray(log_ns, dtype=np.int64)
    if len(datas) != log_ns.shape[0]:
        raise ValueError(f"{len(datas)} messages but {log_ns.shape[0]} log times")
    batches: list[JointStateBatch] = []
    fallback: list[int] = []
    for group in length_groups(datas):
        fallback.extend(group[_decode_rows(byte_rows(datas, group), log_ns[group], batches)].tolist())
    if fallback:
        batches.extend(_decode_fallback([datas[i] for i in fallback], log_ns[fallback], resolve_store(typestore),
                                        problems, topic))
    return batches


def decode_joint_state_rows(
    rows: NDArray[np.uint8],
    log_ns: NDArray[np.int64],
    *,
    typestore: StoreArg = None,
    problems: list[str] | None = None,
    topic: str = "",
) -> list[JointStateBatch]:
    """As :func:`decode_joint_states`, for k messages of one byte length given as ``rows`` (k, L) uint8."""
    batches: list[JointStateBatch] = []
    fallback = _decode_rows(rows, log_ns, batches)
    if fallback.size:
        datas = [rows[i].tobytes() for i in fallback.tolist()]
        batches.extend(_decode_fallback(datas, log_ns[fallback], resolve_store(typestore), problems, topic))
    return batches


def _decode_rows(
    rows: NDArray[np.uint8], log_ns: NDArray[np.int64], batches: list[JointStateBatch]
) -> NDArray[np.intp]:
    """Append the batches of the messages ``rows`` (all of one length) that decode as columns; returns the rows
    left for the per-message fallback."""
    fallback: list[int] = []
    for layout, block, chosen in layout_rounds(rows, _parse_layout, _same_layout, fallback):
        n_pos = layout.counts[0]
        if n_pos == 0 or n_pos != len(layout.names):
            if n_pos:  # positions for only some names: ambiguous, let the fallback report it
                fallback.extend(chosen.tolist())
            continue
        sec = block[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = block[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
        start = layout.position_offset
        positions = block[:, start : start + 8 * n_pos].copy().view("<f8")
        batches.append(JointStateBatch(layout.names, log_ns[chosen], sec * 1_000_000_000 + nsec, positions))
    return np.array(sorted(fallback), dtype=np.intp)


def _same_layout(layout: _Layout, rows: NDArray[np.uint8], first: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Which ``rows`` share ``layout``: the encapsulation, the frame id and the names fix every offset, and the
    sequence counts must match."""
    end = layout.key_end
    match = (rows[:, 12:end] == first[12:end]).all(axis=1) & (rows[:, :2] == first[:2]).all(axis=1)
    candidates = np.flatnonzero(match)
    picked = rows[candidates]
    same_counts = np.ones(candidates.size, dtype=bool)
    for offset, count in zip(layout.count_offsets, layout.counts, strict=True):
        same_counts &= picked[:, offset : offset + 4].copy().view("<u4")[:, 0] == count
    keep = np.zeros(rows.shape[0], dtype=bool)
    keep[candidates[same_counts]] = True
    return keep


class JointStateLayouts:
    """The layouts of single JointState messages, remembered (a publisher repeats one): :meth:`of` finds the
    layout of a message without parsing it when a known one fits, :meth:`read` its stamp and positions."""

    def __init__(self, keep: int = 8) -> None:
        # (encapsulation, frame id and names bytes, the sequence counts' bytes by offset, layout), newest first
        self._known: list[tuple[bytes, bytes, tuple[tuple[int, bytes], ...], _Layout]] = []
        self._keep = keep

    def of(self, data: bytes) -> _Layout | None:
        """The layout of ``data``, or None when it is not read this way (big-endian, no positions, or positions
        that do not match the names: :func:`decode_joint_states` handles those)."""
        for head, key, counts, layout in self._known:
            if data[:2] == head and data[12:layout.key_end] == key and all(data[o:o + 4] == n for o, n in counts):
                return layout
        found = _parse_layout(data)
        if found is None or found.counts[0] == 0 or found.counts[0] != len(found.names):
            return None
        counts = tuple((o, _U32.pack(n)) for o, n in zip(found.count_offsets, found.counts, strict=True))
        self._known = [(data[:2], data[12:found.key_end], counts, found), *self._known][:self._keep]
        return found

    @staticmethod
    def read(layout: _Layout, data: bytes) -> tuple[int, NDArray[np.float64]]:
        """(``header.stamp`` ns, positions (n,)) of ``data``, a message of ``layout``."""
        sec, nanosec = struct.unpack_from("<iI", data, 4)
        positions = np.frombuffer(data, "<f8", count=layout.counts[0], offset=layout.position_offset)
        return sec * 1_000_000_000 + nanosec, positions.astype(np.float64)


def _decode_fallback(
    datas: Sequence[bytes],
    log_ns: NDArray[np.int64],
    typestore: Typestore | None,
    problems: list[str] | None,
    topic: str,
) -> list[JointStateBatch]:
    if typestore is None:
        typestore = default_store()
    batches = []
    bad = 0
    for i, data in enumerate(datas):
        try:
            msg: Any = typestore.deserialize_cdr(data, JOINT_STATE_TYPE)
        except decode_errors():
            bad += 1
            continue
        names = tuple(str(n) for n in msg.name)
        position = np.asarray(msg.position, dtype=np.float64)
        if position.shape[0] == 0:
            continue
        if position.shape[0] != len(names):
            bad += 1
            continue
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        batches.append(
            JointStateBatch(names, log_ns[i : i + 1].copy(), np.array([stamp], np.int64), position[None, :])
        )
    if bad and problems is not None:
        problems.append(
            f"{bad} JointState message(s) on {topic or 'a topic'} could not be decoded or have a position count "
            "that differs from their name count: skipped"
        )
    return batches


def merge_joint_states(sources: Sequence[tuple[str, Sequence[JointStateBatch]]]) -> JointTrajectory:
    """Merge batches from several topics into one :class:`JointTrajectory` (rows sorted by log time, stable)."""
    all_batches = [(ti, b) for ti, (_, batches) in enumerate(sources) for b in batches if b.log_ns.size]
    if not all_batches:
        return JointTrajectory.empty()
    all_batches.sort(key=lambda item: int(item[1].log_ns[0]))
    names: list[str] = []
    index: dict[str, int] = {}
    for _, batch in all_batches:
        for name in batch.names:
            if name not in index:
                index[name] = len(names)
                names.append(name)
    total = sum(b.log_ns.shape[0] for _, b in all_batches)
    values = np.full((total, len(names)), np.nan)
    stamps = np.empty(total, np.int64)
    headers = np.empty(total, np.int64)
    topics = np.empty(total, np.int32)
    row = 0
    for topic_index, batch in all_batches:
        k = batch.log_ns.shape[0]
        cols = np.fromiter((index[n] for n in batch.names), dtype=np.intp, count=len(batch.names))
        values[row : row + k, cols] = batch.positions
        stamps[row : row + k] = batch.log_ns
        headers[row : row + k] = batch.header_ns
        topics[row : row + k] = topic_index
        row += k
    order = np.argsort(stamps, kind="stable")
    values, stamps, headers, topics = values[order], stamps[order], headers[order], topics[order]
    return JointTrajectory(stamps, names, forward_fill(values), headers, topics, [t for t, _ in sources])


def forward_fill(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, N) -> (T, N) with each NaN replaced by the latest non-NaN value above it (NaN if none)."""
    if values.size == 0:
        return values
    known = ~np.isnan(values)
    rows = np.where(known, np.arange(values.shape[0], dtype=np.int64)[:, None], -1)
    np.maximum.accumulate(rows, axis=0, out=rows)
    filled: NDArray[np.float64] = values[np.maximum(rows, 0), np.arange(values.shape[1])[None, :]]
    filled[rows < 0] = np.nan
    return filled
