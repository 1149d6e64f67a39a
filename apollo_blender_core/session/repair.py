"""``repair_session``: rewrite a truncated MCAP (writer killed, power cut) as a complete file.

Every complete record before the damage is kept: schemas, channels, messages (those inside a chunk the file ends
in included), attachments and metadata; a complete chunk whose content is corrupt is skipped and the records after
it are kept. The session metadata record, when present, is brought up to date (message counts, start/end) and
notes the repair. Works on any MCAP, not only ours (a killed ``ros2 bag record`` leaves the same damage).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from apollo_blender_core.errors import SessionError
from apollo_blender_core.progress import Progress
from apollo_blender_core.session.format import METADATA_NAME, SESSION_FORMAT, decode_metadata, encode_metadata
from apollo_blender_core.session.sources.mcap_records import (
    MAGIC,
    AttachmentRecord,
    ChannelRecord,
    Handlers,
    HeaderRecord,
    MetadataRecord,
    SchemaRecord,
    TornFileError,
)

if TYPE_CHECKING:
    from mcap.writer import Writer


@dataclass
class RepairReport:
    """What :func:`repair_session` kept."""

    messages: int = 0
    attachments: int = 0
    metadata: int = 0
    channels: int = 0
    complete: bool = True  # whether the input already was a complete file
    problems: list[str] = field(default_factory=list)


def repair_session(
    source: str | os.PathLike[str], target: str | os.PathLike[str], *, progress: bool = False
) -> RepairReport:
    """Copy every readable record of ``source`` into a new, complete MCAP at ``target``.

    Raises:
        SessionError: ``source`` is not an MCAP file, ``target`` is ``source`` or cannot be written.
    """
    from mcap.writer import CompressionType, Writer

    src, dst = Path(source), Path(target)
    if not src.is_file():
        raise SessionError(f"no such session file: {src}")
    if dst.exists() and dst.resolve() == src.resolve():
        raise SessionError(f"repair writes a new file: give an output path other than {src}")
    with open(src, "rb") as f:
        head = f.read(8)
        size = f.seek(0, 2)
    if head != MAGIC:
        raise SessionError(
            f"{src} is not an MCAP file (repair works on .mcap sessions and bags; convert other bags with "
            "'apollo-blender convert')"
        )
    bar = Progress(size, unit="B", unit_scale=True, desc=f"repair {src.name}") if progress else None
    try:
        out = open(dst, "wb")
    except OSError as exc:
        raise SessionError(f"cannot write {dst}: {exc.strerror or exc}") from None
    try:
        copy = _Copy(Writer(out, compression=CompressionType.LZ4), src)
        copy.run(size, bar)
        copy.finish()
    except BaseException:
        out.close()
        dst.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    out.close()
    return copy.report


class _Copy:
    """The records of one damaged file, written to a new one as they are read."""

    def __init__(self, writer: Writer, src: Path) -> None:
        self.writer, self.src = writer, src
        self.report = RepairReport()
        self.started = False
        self.schema_ids: dict[int, int] = {}
        self.schemas: dict[int, SchemaRecord] = {}
        self.channel_ids: dict[int, int] = {}
        self.pending_channels: dict[int, ChannelRecord] = {}
        self.topics: dict[int, str] = {}
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.start: int | None = None
        self.end: int | None = None
        self.session_meta: dict[str, str] | None = None
        self.other_meta: list[MetadataRecord] = []

    def run(self, size: int, bar: Progress | None) -> None:
        from apollo_blender_core.session.sources.mcap_scan import ChannelRun, scan_mcap

        handlers = Handlers(self.on_schema, self.on_channel, self.on_attachment, self.on_metadata, self.on_header)
        bad_chunks: list[str] = []
        with open(self.src, "rb") as f:
            try:
                for record in scan_mcap(f, handlers, on_bad_chunk=bad_chunks):
                    assert not isinstance(record, ChannelRun)  # no runs asked for
                    self.on_message(*record)
                    if bar is not None and self.report.messages % 4096 == 0:
                        bar.set_count(f.tell())
            except TornFileError as exc:
                if not self.started:
                    raise SessionError(f"{self.src} ends before its MCAP header; nothing to repair") from None
                self.report.complete = False
                self.report.problems.append(f"stopped at byte {f.tell()} of {size}: {exc}")
        if bad_chunks:
            self.report.complete = False
            self.report.problems.extend(bad_chunks)

    def on_header(self, record: HeaderRecord) -> None:
        self.writer.start(profile=record.profile, library=record.library or "apollo_blender repair")
        self.started = True

    def _check_started(self) -> None:
        if not self.started:
            raise SessionError(f"{self.src} has no MCAP header record; it cannot be repaired")

    def on_schema(self, record: SchemaRecord) -> None:
        self._check_started()
        if record.id not in self.schema_ids:
            self.schema_ids[record.id] = self.writer.register_schema(record.name, record.encoding, record.data)
            self.schemas[record.id] = record
            for channel in [c for c in self.pending_channels.values() if c.schema_id == record.id]:
                del self.pending_channels[channel.id]
                self.on_channel(channel)

    def on_channel(self, record: ChannelRecord) -> None:
        self._check_started()
        if record.id in self.channel_ids:
            return
        if record.schema_id and record.schema_id not in self.schema_ids:
            self.pending_channels[record.id] = record
            return
        self.channel_ids[record.id] = self.writer.register_channel(
            record.topic, record.message_encoding, self.schema_ids.get(record.schema_id, 0), dict(record.metadata)
        )
        self.topics[record.id] = record.topic
        schema = self.schemas.get(record.schema_id)
        self.types[record.topic] = schema.name if schema is not None else ""

    def on_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes) -> None:
        channel = self.channel_ids.get(channel_id)
        if channel is None:
            return
        self.writer.add_message(channel, log_time, data, publish_time, sequence)
        self.report.messages += 1
        topic = self.topics[channel_id]
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.start = log_time if self.start is None else min(self.start, log_time)
        self.end = log_time if self.end is None else max(self.end, log_time)

    def on_attachment(self, record: AttachmentRecord) -> None:
        self._check_started()
        self.writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
        self.report.attachments += 1

    def on_metadata(self, record: MetadataRecord) -> None:
        self._check_started()
        if record.name == METADATA_NAME:
            self.session_meta = dict(record.metadata)
        else:
            self.other_meta.append(record)

    def finish(self) -> None:
        report, writer = self.report, self.writer
        if not self.started:
            raise SessionError(f"{self.src} ends before its MCAP header; nothing to repair")
        if self.pending_channels:
            report.problems.append(f"{len(self.pending_channels)} channel(s) without their schema were dropped")
        for record in self.other_meta:
            writer.add_metadata(record.name, dict(record.metadata))
            report.metadata += 1
        meta = self.session_meta
        if meta is not None and meta.get("format") == SESSION_FORMAT:
            decoded = decode_metadata(meta)
            decoded["topics"] = {t: {"type": self.types.get(t, ""), "count": n} for t, n in sorted(self.counts.items())}
            if self.start is not None and self.end is not None:
                decoded["start_ns"], decoded["end_ns"] = self.start, self.end
            info = dict(decoded.get("info") or {})
            if not report.complete:
                info["repaired"] = f"rewritten from a damaged file ({self.src.name}); data after the damage is lost"
            decoded["info"] = info
            meta = encode_metadata(decoded)
        if meta is not None:
            writer.add_metadata(METADATA_NAME, meta)
            report.metadata += 1
        report.channels = len(self.channel_ids)
        writer.finish()  # type: ignore[no-untyped-call]
