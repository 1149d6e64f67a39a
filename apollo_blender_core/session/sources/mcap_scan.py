"""A fast, damage-tolerant linear pass over an MCAP file's data section (the records we need, nothing else).

The ``mcap`` library parses each record through a generic stream object (~15 us per message); reading a
1 kHz, 10-minute session that way takes seconds. Here a chunk is decompressed once and its records are walked
with ``struct.unpack_from``. Record layouts follow the MCAP specification (https://mcap.dev/spec): little-endian,
``opcode u8, length u64, body``; strings are ``u32 length + UTF-8``, byte arrays ``u32``/``u64 length + bytes``,
maps ``u32 byte length + key/value strings``. Unknown opcodes are skipped; the pass stops at ``DataEnd``
(the summary only repeats what came before).

Damage (a torn record, a chunk that does not decompress) raises :class:`TornFileError` after every complete record
before it has been delivered.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator
from typing import IO, NamedTuple

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x03, 0x04, 0x05, 0x06
OP_ATTACHMENT, OP_METADATA, OP_DATA_END = 0x09, 0x0C, 0x0F
_RECORD = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_MAX_RECORD = 4 << 30  # a length field beyond this is damage, not a record
_MAX_TIME = (1 << 63) - 1


class TornFileError(Exception):
    """The file ends inside a record or holds a record that cannot be read."""


class SchemaRecord(NamedTuple):
    id: int
    name: str
    encoding: str
    data: bytes


class ChannelRecord(NamedTuple):
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class AttachmentRecord(NamedTuple):
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes


class MetadataRecord(NamedTuple):
    name: str
    metadata: dict[str, str]


class _Cursor:
    """Reads the fields of one record body."""

    __slots__ = ("buf", "pos")

    def __init__(self, buf: bytes, pos: int) -> None:
        self.buf, self.pos = buf, pos

    def u16(self) -> int:
        (v,) = _U16.unpack_from(self.buf, self.pos)
        self.pos += 2
        return int(v)

    def u32(self) -> int:
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def u64(self) -> int:
        (v,) = _U64.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(v)

    def raw(self, n: int) -> bytes:
        if self.pos + n > len(self.buf):
            raise TornFileError("a field runs past its record")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return bytes(out)

    def string(self) -> str:
        return self.raw(self.u32()).decode("utf-8", errors="replace")

    def mapping(self) -> dict[str, str]:
        end = self.pos + 4 + self.u32()
        out: dict[str, str] = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    if compression == "zstd":
        import zstandard

        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    raise TornFileError(f"chunk compression {compression!r} is not supported (only lz4 and zstd)")


def scan_mcap(
    f: IO[bytes],
    *,
    on_schema: Callable[[SchemaRecord], None],
    on_channel: Callable[[ChannelRecord], None],
    on_attachment: Callable[[AttachmentRecord], None] | None = None,
    on_metadata: Callable[[MetadataRecord], None] | None = None,
    read_attachments: bool = True,
    on_bad_chunk: Callable[[str], None] | None = None,
) -> Iterator[tuple[int, int, bytes]]:
    """Yield ``(channel_id, log_time_ns, data)`` of every message, calling the callbacks for the other records
    as they appear (a channel always before its messages).

    A complete chunk record whose content cannot be read (bit rot, a bad compressor) is passed to
    ``on_bad_chunk`` with the reason and skipped, so the chunks after it are still read; without the callback it
    raises.

    Raises:
        TornFileError: at the first damaged or missing byte (everything before it was delivered).
    """
    if f.read(8) != MAGIC:
        raise TornFileError("the file does not start with the MCAP magic")
    here = f.tell()
    file_size = f.seek(0, 2)
    f.seek(here)
    while True:
        head = f.read(9)
        if not head:
            return  # ended cleanly between records, without DataEnd: a killed writer's last flush
        if len(head) < 9:
            raise TornFileError("the file ends inside a record header")
        op, length = _RECORD.unpack(head)
        if length > _MAX_RECORD:
            raise TornFileError(f"a record claims {length} bytes")
        if (op == OP_ATTACHMENT and not read_attachments) or op not in (
            OP_CHUNK, OP_MESSAGE, OP_SCHEMA, OP_CHANNEL, OP_ATTACHMENT, OP_METADATA, OP_DATA_END
        ):
            if f.seek(length, 1) > file_size:  # header, indexes, unknown opcodes: not needed
                raise TornFileError("the file ends inside a record")
            continue
        body = f.read(length)
        if len(body) < length:
            raise TornFileError("the file ends inside a record")
        if op == OP_DATA_END:
            return
        if op == OP_CHUNK:
            try:
                cur = _Cursor(body, _CHUNK.size)
                _, _, size, crc = _CHUNK.unpack_from(body, 0)
                compression = cur.string()
                records = _decompress(compression, cur.raw(cur.u64()), size)
                if len(records) != size or (crc and zlib.crc32(records) != crc):
                    raise TornFileError("its size or CRC does not match")
            except Exception as exc:  # lz4/zstd errors, struct.error on a short body
                reason = str(exc) if isinstance(exc, TornFileError) else f"{type(exc).__name__}: {exc}"
                if on_bad_chunk is None:
                    raise TornFileError(f"a chunk cannot be read ({reason})") from None
                on_bad_chunk(f"a chunk at byte {f.tell() - length - 9} cannot be read ({reason}): skipped")
                continue
            yield from _walk(records, on_schema, on_channel, on_attachment, on_metadata)
        else:
            yield from _walk(head + body, on_schema, on_channel, on_attachment, on_metadata)


def _walk(
    buf: bytes,
    on_schema: Callable[[SchemaRecord], None],
    on_channel: Callable[[ChannelRecord], None],
    on_attachment: Callable[[AttachmentRecord], None] | None,
    on_metadata: Callable[[MetadataRecord], None] | None,
) -> Iterator[tuple[int, int, bytes]]:
    pos, n = 0, len(buf)
    unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while pos + 9 <= n:
        op, length = unpack_record(buf, pos)
        start = pos + 9
        end = start + length
        if end > n:
            raise TornFileError("a record runs past the end of its chunk")
        if op == OP_MESSAGE:
            if length < 22:
                raise TornFileError("a message record is shorter than its header")
            channel_id, _, log_time, _ = unpack_message(buf, start)
            if log_time <= _MAX_TIME:  # beyond int64 nanoseconds is damage, not a time
                yield channel_id, log_time, buf[start + 22 : end]
        elif op in (OP_SCHEMA, OP_CHANNEL, OP_ATTACHMENT, OP_METADATA):
            try:
                _dispatch(op, _Cursor(buf[start:end], 0), on_schema, on_channel, on_attachment, on_metadata)
            except struct.error:
                raise TornFileError("a record is shorter than its fields") from None
        pos = end


def _dispatch(
    op: int,
    cur: _Cursor,
    on_schema: Callable[[SchemaRecord], None],
    on_channel: Callable[[ChannelRecord], None],
    on_attachment: Callable[[AttachmentRecord], None] | None,
    on_metadata: Callable[[MetadataRecord], None] | None,
) -> None:
    if op == OP_SCHEMA:
        on_schema(SchemaRecord(cur.u16(), cur.string(), cur.string(), cur.raw(cur.u32())))
    elif op == OP_CHANNEL:
        on_channel(ChannelRecord(cur.u16(), cur.u16(), cur.string(), cur.string(), cur.mapping()))
    elif op == OP_ATTACHMENT and on_attachment is not None:
        log_time, create_time = cur.u64(), cur.u64()
        name, media_type = cur.string(), cur.string()
        on_attachment(AttachmentRecord(log_time, create_time, name, media_type, cur.raw(cur.u64())))
    elif op == OP_METADATA and on_metadata is not None:
        on_metadata(MetadataRecord(cur.string(), cur.mapping()))
