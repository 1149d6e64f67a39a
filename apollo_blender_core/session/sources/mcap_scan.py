"""A fast, damage-tolerant linear pass over an MCAP file's data section (the records we need, nothing else).

The ``mcap`` library parses each record through a generic stream object (~15 us per message); reading a
1 kHz, 10-minute session that way takes seconds. Here a chunk is decompressed once and its records are walked
with ``struct.unpack_from``; where many message records of one channel and one length follow each other (a
joint-state stream), their headers are checked in bulk with numpy, and the runs of a channel in one chunk (split
by other topics' messages, e.g. a point cloud every hundred joint states) come out as one :class:`ChannelRun` of
columns. Unknown opcodes are skipped; the pass stops at ``DataEnd`` (the summary only
repeats what came before). The file is read, and its chunks decompressed and CRC-checked, in a thread a few records
ahead of the walk (those calls release the GIL, so on a second core they overlap the decoding); what goes wrong
there comes out in file order, as it would without the thread.

Damage: every complete record before it is delivered, then :class:`TornFileError` is raised. That includes the
records of a chunk the file ends inside (a killed writer's last chunk): an uncompressed chunk's complete records
are walked as they are, an LZ4 or zstd chunk is decompressed as far as its bytes go. A complete chunk whose
content is corrupt (it does not decompress, or its CRC differs) is reported and skipped whole: nothing in it can
be trusted.
"""

from __future__ import annotations

import contextlib
import queue
import struct
import threading
from collections.abc import Collection, Iterator
from typing import IO, NamedTuple

import numpy as np
from numpy.typing import NDArray

try:  # the ``fast`` extra: the same CRC-32, several times faster
    from zlib_ng.zlib_ng import crc32
except ImportError:
    from zlib import crc32

from apollo_blender_core.session.sources.mcap_records import (
    CHUNK,
    MAGIC,
    MAX_RECORD,
    MESSAGE,
    MESSAGE_HEADER,
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_HEADER,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    RECORD,
    Cursor,
    Handlers,
    MessageRecord,
    TornFileError,
    dispatch,
)

_MAX_TIME = (1 << 63) - 1
_DISPATCHED = (OP_SCHEMA, OP_CHANNEL, OP_ATTACHMENT, OP_METADATA, OP_HEADER)
_MIN_RUN = 16  # fewer equal records than this are cheaper one by one
_PROBE_GAP = 64  # after a failed bulk probe, records walked one by one before the next


class ChannelRun(NamedTuple):
    """``k`` message records of one channel, in file order, all ``L`` data bytes long: ``log_ns`` (k,) int64 and
    ``rows`` (k, L) uint8, one message's data per row. Messages of other channels stored between them may come
    before the run."""

    channel_id: int
    log_ns: NDArray[np.int64]
    rows: NDArray[np.uint8]


def scan_mcap(
    f: IO[bytes],
    handlers: Handlers,
    *,
    read_attachments: bool = True,
    on_bad_chunk: list[str] | None = None,
    runs: Collection[int] = (),
) -> Iterator[MessageRecord | ChannelRun]:
    """Yield every message record in file order, calling ``handlers`` for the other records as they appear (a
    channel always before its messages).

    Args:
        read_attachments: parse attachment records (False: skip their bytes, e.g. when the summary listed them).
        on_bad_chunk: a list to append a note to for each complete chunk whose content cannot be read; the chunk
            is skipped and the pass goes on. None: raise instead.
        runs: channel ids whose messages may come as :class:`ChannelRun` items (the collection may grow while
            the pass runs, e.g. from ``handlers.on_channel``).

    Raises:
        TornFileError: at the first damaged or missing byte (everything before it was delivered), or at the end
            of a file without ``DataEnd`` (the writer never finished it).
    """
    if f.read(8) != MAGIC:
        raise TornFileError("the file does not start with the MCAP magic")
    with _ReadAhead(_data_section(f, read_attachments)) as blocks:
        for block in blocks:
            if block.problem is not None:
                if block.torn or on_bad_chunk is None:
                    raise TornFileError(f"a chunk at byte {block.at} cannot be read ({block.problem})")
                on_bad_chunk.append(f"a chunk at byte {block.at} cannot be read ({block.problem}): skipped")
                continue
            yield from _walk(block.records, handlers, runs, torn=block.torn)
            if block.torn:
                raise TornFileError(f"the file ends inside the chunk at byte {block.at}: its complete records were "
                                    "read")


class _Block(NamedTuple):
    """Records read from the data section: a chunk's (decompressed; ``problem`` says why it cannot be read) or one
    record outside chunks (``torn``: the file ends inside the chunk)."""

    at: int
    records: bytes
    torn: bool = False
    problem: str | None = None


def _data_section(f: IO[bytes], read_attachments: bool) -> Iterator[_Block]:
    """The data section's records as :class:`_Block` items, up to ``DataEnd`` (the file's bytes are read,
    chunks decompressed and checked here: the part of the work that can run beside the decoding)."""
    here = f.tell()
    file_size = f.seek(0, 2)
    f.seek(here)
    while True:
        at = f.tell()
        head = f.read(9)
        if not head:
            raise TornFileError("the file ends without a DataEnd record (its writer did not finish it)")
        if len(head) < 9:
            raise TornFileError("the file ends inside a record header")
        op, length = RECORD.unpack(head)
        if length > MAX_RECORD:
            raise TornFileError(f"a record at byte {at} claims {length} bytes")
        if op not in (OP_CHUNK, OP_MESSAGE, OP_DATA_END, *_DISPATCHED) or (
            op == OP_ATTACHMENT and not read_attachments
        ):
            if f.seek(length, 1) > file_size:  # indexes, unknown opcodes: not needed
                raise TornFileError("the file ends inside a record")
            continue
        body = f.read(length)
        torn = len(body) < length
        if op != OP_CHUNK:
            if torn:
                raise TornFileError("the file ends inside a record")
            if op == OP_DATA_END:
                return
            yield _Block(at, head + body)
            continue
        try:
            yield _Block(at, _chunk_records(body, torn), torn)
        except TornFileError as exc:
            yield _Block(at, b"", torn, str(exc))


class _ReadAhead:
    """Runs an iterator in a thread, at most ``depth`` items ahead of its consumer (file reads, LZ4, zstd and CRC
    release the GIL, so on a second core they overlap the decoding). The items come out in order; an exception
    the iterator raises comes out where it was raised, after the items before it. Use as a context manager: on
    leaving, the thread is stopped and joined."""

    _END = object()

    def __init__(self, items: Iterator[_Block], depth: int = 3) -> None:
        self._items = items
        self._queue: queue.Queue[object] = queue.Queue(depth)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._produce, name="mcap-read-ahead", daemon=True)

    def __enter__(self) -> Iterator[_Block]:
        self._thread.start()
        return self._consume()

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        while self._thread.is_alive():  # free a slot for a producer waiting to put, until it sees the stop
            with contextlib.suppress(queue.Empty):
                self._queue.get(timeout=0.01)
        self._thread.join()

    def _produce(self) -> None:
        try:
            for item in self._items:
                self._queue.put(item)
                if self._stop.is_set():
                    return
            self._queue.put(self._END)
        except BaseException as exc:  # handed to the consumer, raised there
            self._queue.put(exc)

    def _consume(self) -> Iterator[_Block]:
        while True:
            item = self._queue.get()
            if item is self._END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item  # type: ignore[misc]


def _chunk_records(body: bytes, torn: bool) -> bytes:
    """The records a chunk body holds: all of them, checked against the chunk's size and CRC, or (``torn``: the
    body was cut) as many bytes as its part decodes to."""
    try:
        _, _, size, crc = CHUNK.unpack_from(body, 0)
        cur = Cursor(body, CHUNK.size)
        compression = cur.string()
        stored = cur.u64()
        data = body[cur.pos : cur.pos + stored]
    except struct.error:
        raise TornFileError("the chunk is shorter than its fields") from None
    if torn:
        return _decompress_part(compression, data)
    records = _decompress(compression, data, size)
    if len(records) != size or (crc and crc32(records) != crc):
        raise TornFileError("its size or CRC does not match")
    return records


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "lz4":
        import lz4.frame

        try:
            return bytes(lz4.frame.decompress(data))
        except RuntimeError as exc:  # lz4's only error kind
            raise TornFileError(f"LZ4: {exc}") from None
    if compression == "zstd":
        import zstandard

        try:
            return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
        except zstandard.ZstdError as exc:
            raise TornFileError(f"zstd: {exc}") from None
    raise TornFileError(f"chunk compression {compression!r} is not supported (only lz4 and zstd)")


def _decompress_part(compression: str, data: bytes) -> bytes:
    """What the first part of a compressed stream decodes to (streaming decompression up to the cut)."""
    if compression == "lz4":
        import lz4.frame

        try:
            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data))
        except RuntimeError as exc:
            raise TornFileError(f"LZ4: {exc}") from None
    if compression == "zstd":
        import zstandard

        try:
            return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(data))
        except zstandard.ZstdError as exc:
            raise TornFileError(f"zstd: {exc}") from None
    return _decompress(compression, data, len(data))


def _walk(buf: bytes, handlers: Handlers, runs: Collection[int], *, torn: bool) -> Iterator[MessageRecord | ChannelRun]:
    """The records of ``buf`` (a chunk's records, or one record); ``torn``: ``buf`` was cut, so a last record
    running past its end is the cut (skipped), not damage.

    The runs of a channel in ``buf`` (of one length) are gathered into one :class:`ChannelRun`, yielded at the end
    or just before a single message of that channel, so each channel's messages keep their order."""
    pos, n = 0, len(buf)
    unpack_record, unpack_message = RECORD.unpack_from, MESSAGE.unpack_from
    column: NDArray[np.uint8] | None = None
    pending: dict[int, list[tuple[int, int, int]]] = {}  # channel id -> its runs (pos, stride, count) not yielded
    next_probe = 0
    while pos + 9 <= n:
        op, length = unpack_record(buf, pos)
        start = pos + 9
        end = start + length
        if end > n or (op == OP_MESSAGE and length < MESSAGE.size):
            yield from _gathered(column, pending, list(pending))
            if end <= n:
                raise TornFileError("a message record is shorter than its header")
            if torn:
                return
            raise TornFileError("a record runs past the end of its chunk")
        if op == OP_MESSAGE:
            channel_id, sequence, log_time, publish_time = unpack_message(buf, start)
            stride = end - pos
            if pos >= next_probe and channel_id in runs and (n - pos) // stride >= _MIN_RUN:
                if column is None:
                    column = np.frombuffer(buf, np.uint8)
                count = _run_length(column, pos, stride)
                if count >= _MIN_RUN:
                    if channel_id in pending and pending[channel_id][0][1] != stride:  # runs of one length only
                        yield from _gathered(column, pending, [channel_id])
                    pending.setdefault(channel_id, []).append((pos, stride, count))
                    pos += count * stride
                    continue
                next_probe = pos + _PROBE_GAP * stride
            if channel_id in pending:
                yield from _gathered(column, pending, [channel_id])
            if log_time <= _MAX_TIME:  # beyond int64 nanoseconds is damage, not a time
                yield channel_id, sequence, log_time, publish_time, buf[start + MESSAGE.size : end]
        elif op in _DISPATCHED:
            dispatch(op, buf[start:end], handlers)
        pos = end
    yield from _gathered(column, pending, list(pending))


def _gathered(column: NDArray[np.uint8] | None, pending: dict[int, list[tuple[int, int, int]]],
              channels: list[int]) -> Iterator[ChannelRun]:
    """The pending runs of ``channels`` as one :class:`ChannelRun` each (removed from ``pending``)."""
    for channel_id in channels:
        segments = pending.pop(channel_id)
        assert column is not None  # runs are found in it
        yield _channel_run(column, channel_id, segments)


def _run_length(column: NDArray[np.uint8], pos: int, stride: int) -> int:
    """How many records from ``pos`` on, ``stride`` bytes apart, repeat the opcode, length and channel id of the
    one at ``pos`` (so each is a message of that channel and length, and the next starts right after it)."""
    limit = (column.shape[0] - pos) // stride
    head = column[pos : pos + 11]
    count, probe = 1, 16
    while count < limit:
        m = min(probe, limit - count)
        start = pos + count * stride
        same = (column[start : start + m * stride].reshape(m, stride)[:, :11] == head).all(axis=1)
        if not same.all():
            return count + int(same.argmin())
        count += m
        probe *= 4
    return count


def _channel_run(column: NDArray[np.uint8], channel_id: int, segments: list[tuple[int, int, int]]) -> ChannelRun:
    """One run of the records at ``segments`` ((pos, stride, count) each, all of one stride), copied once."""
    blocks = [column[pos : pos + count * stride].reshape(count, stride) for pos, stride, count in segments]
    log_ns = np.concatenate([b[:, 15:23] for b in blocks]).view("<u8")[:, 0]  # after opcode, length, channel, sequence
    rows = np.concatenate([b[:, MESSAGE_HEADER:] for b in blocks])
    valid = log_ns <= _MAX_TIME
    if not valid.all():
        log_ns, rows = log_ns[valid], rows[valid]
    return ChannelRun(channel_id, log_ns.astype(np.int64), rows)
