"""MCAP records: their layouts, the record types the sources use, and reading a file's summary section.

Layouts follow the MCAP specification (https://mcap.dev/spec): little-endian, ``opcode u8, length u64, body``;
strings are ``u32 length + UTF-8``, byte arrays ``u32``/``u64 length + bytes``, maps ``u32 byte length +
key/value pairs``. Any damage met while parsing is a :class:`TornFileError`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, NamedTuple

from apollo_blender_core.errors import SessionError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x09, 0x0A, 0x0B, 0x0C, 0x0D
OP_DATA_END = 0x0F
RECORD = struct.Struct("<BQ")
MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
MESSAGE_HEADER = 9 + MESSAGE.size  # opcode, length and the fixed fields before a message's data
CHUNK = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, summary crc
_STATISTICS = struct.Struct("<QHIIIIQQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
MAX_RECORD = 4 << 30  # a length field beyond this is damage, not a record


class TornFileError(SessionError):
    """The file ends inside a record or holds a record that cannot be read."""


class HeaderRecord(NamedTuple):
    profile: str
    library: str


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


#: one message record: channel id, sequence, log time (ns), publish time (ns), data
MessageRecord = tuple[int, int, int, int, bytes]


@dataclass
class Handlers:
    """Callbacks for the records other than messages, called as they are met (``None``: not wanted)."""

    on_schema: Callable[[SchemaRecord], None]
    on_channel: Callable[[ChannelRecord], None]
    on_attachment: Callable[[AttachmentRecord], None] | None = None
    on_metadata: Callable[[MetadataRecord], None] | None = None
    on_header: Callable[[HeaderRecord], None] | None = None


class Cursor:
    """Reads the fields of one record body."""

    __slots__ = ("buf", "pos")

    def __init__(self, buf: bytes, pos: int = 0) -> None:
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


def dispatch(op: int, body: bytes, handlers: Handlers) -> None:
    """Parse one non-message record body and hand it to its callback."""
    cur = Cursor(body)
    try:
        if op == OP_SCHEMA:
            handlers.on_schema(SchemaRecord(cur.u16(), cur.string(), cur.string(), cur.raw(cur.u32())))
        elif op == OP_CHANNEL:
            handlers.on_channel(ChannelRecord(cur.u16(), cur.u16(), cur.string(), cur.string(), cur.mapping()))
        elif op == OP_ATTACHMENT and handlers.on_attachment is not None:
            log_time, create_time = cur.u64(), cur.u64()
            name, media_type = cur.string(), cur.string()
            handlers.on_attachment(AttachmentRecord(log_time, create_time, name, media_type, cur.raw(cur.u64())))
        elif op == OP_METADATA and handlers.on_metadata is not None:
            handlers.on_metadata(MetadataRecord(cur.string(), cur.mapping()))
        elif op == OP_HEADER and handlers.on_header is not None:
            handlers.on_header(HeaderRecord(cur.string(), cur.string()))
    except struct.error:
        raise TornFileError("a record is shorter than its fields") from None


@dataclass
class Summary:
    """What an MCAP summary section lists: message counts per channel id, and where the attachment and metadata
    records lie (``(offset, length)`` of each whole record)."""

    channel_message_counts: dict[int, int] = field(default_factory=dict)
    attachments: list[tuple[int, int]] = field(default_factory=list)
    metadata: list[tuple[int, int]] = field(default_factory=list)


def read_summary(f: IO[bytes], handlers: Handlers) -> Summary | None:
    """Read the summary section of an MCAP file: schemas and channels go to ``handlers``, then every attachment
    and metadata record the summary indexes. None when the file has no summary (a killed writer's file ends
    before it).

    Raises:
        TornFileError: the footer points at a summary that cannot be read.
    """
    size = f.seek(0, 2)
    if size < 2 * len(MAGIC) + _FOOTER.size:
        return None
    f.seek(size - len(MAGIC) - _FOOTER.size)
    tail = f.read()
    if tail[-len(MAGIC) :] != MAGIC:
        return None
    op, length, summary_start, summary_offset_start, _ = _FOOTER.unpack_from(tail)
    if op != OP_FOOTER or length != _FOOTER.size - 9 or summary_start == 0:
        return None
    footer_at = size - len(MAGIC) - _FOOTER.size
    end = summary_offset_start or footer_at
    if not len(MAGIC) <= summary_start <= end <= footer_at:
        raise TornFileError(f"the footer points at a summary at bytes {summary_start}..{end} of {size}")
    f.seek(summary_start)
    buf = f.read(end - summary_start)
    summary = Summary()
    pos = 0
    while pos + 9 <= len(buf):
        op, length = RECORD.unpack_from(buf, pos)
        body = buf[pos + 9 : pos + 9 + length]
        if len(body) < length:
            raise TornFileError("a summary record runs past the summary")
        try:
            if op == OP_STATISTICS:
                counts = Cursor(body, _STATISTICS.size)
                stop = counts.pos + 4 + counts.u32()
                while counts.pos < stop:
                    channel_id = counts.u16()
                    summary.channel_message_counts[channel_id] = counts.u64()
            elif op in (OP_ATTACHMENT_INDEX, OP_METADATA_INDEX):
                cur = Cursor(body)
                (summary.attachments if op == OP_ATTACHMENT_INDEX else summary.metadata).append((cur.u64(), cur.u64()))
            else:
                dispatch(op, body, handlers)
        except struct.error:
            raise TornFileError("a summary record is shorter than its fields") from None
        pos += 9 + length
    for offset, length in summary.attachments + summary.metadata:
        if offset + length > footer_at or length < 9:
            raise TornFileError(f"the summary indexes a record at bytes {offset}..{offset + length} of {size}")
        f.seek(offset)
        record = f.read(length)
        op, _ = RECORD.unpack_from(record)
        if op not in (OP_ATTACHMENT, OP_METADATA):
            raise TornFileError(f"the summary indexes a record at byte {offset} that is not an attachment or metadata")
        dispatch(op, record[9:], handlers)
    return summary
