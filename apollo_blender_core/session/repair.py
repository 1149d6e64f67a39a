"""``repair_session``: rewrite a truncated MCAP (writer killed, power cut) as a complete file.

Every record before the damage is kept: schemas, channels, every message of every complete chunk, attachments
and metadata. The session metadata record, when present, is brought up to date (message counts, start/end) and
notes the repair. Works on any MCAP, not only ours (a killed ``ros2 bag record`` leaves the same damage).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session.format import METADATA_NAME, SESSION_FORMAT, decode_metadata, encode_metadata

_MAX_RESYNCS = 100  # damaged records skipped before giving up on the rest of the file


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
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    src, dst = Path(source), Path(target)
    if not src.is_file():
        raise SessionError(f"no such session file: {src}")
    if dst.exists() and dst.resolve() == src.resolve():
        raise SessionError(f"repair writes a new file: give an output path other than {src}")
    with open(src, "rb") as f:
        head = f.read(8)
        size = f.seek(0, 2)
    if head != b"\x89MCAP0\r\n":
        raise SessionError(
            f"{src} is not an MCAP file (repair works on .mcap sessions and bags; convert other bags with "
            "'apollo-blender convert')"
        )
    report = RepairReport()
    bar: Any = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=size, unit="B", unit_scale=True, desc=f"repair {src.name}", leave=False)
    try:
        out = open(dst, "wb")
    except OSError as exc:
        raise SessionError(f"cannot write {dst}: {exc.strerror or exc}") from None
    try:
        writer = Writer(out, compression=CompressionType.LZ4)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        channel_of_schema: dict[int, Any] = {}
        pending_channels: dict[int, Any] = {}
        counts: dict[str, int] = {}
        topics: dict[int, str] = {}
        types: dict[str, str] = {}
        start: int | None = None
        end: int | None = None
        session_meta: dict[str, str] | None = None
        other_meta: list[Any] = []
        started = False
        with open(src, "rb") as f:
            records = StreamReader(f, skip_magic=False, validate_crcs=True).records
            resyncs = 0
            while True:
                before = f.tell()
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception as exc:  # the mcap library raises many kinds on a torn end or a bad chunk
                    report.complete = False
                    if f.tell() < size and f.tell() > before and resyncs < _MAX_RESYNCS:
                        # a whole record was read but could not be decoded (a damaged chunk): go on after it
                        resyncs += 1
                        report.problems.append(
                            f"skipped a damaged record at bytes {before}..{f.tell()} ({type(exc).__name__})"
                        )
                        records = StreamReader(f, skip_magic=True, validate_crcs=True).records
                        continue
                    report.problems.append(f"stopped at byte {f.tell()} of {size}: {type(exc).__name__}")
                    break
                if bar is not None:
                    bar.n = f.tell()
                    bar.refresh()
                if isinstance(record, Header):
                    writer.start(profile=record.profile, library=record.library or "apollo_blender repair")
                    started = True
                elif not started:
                    raise SessionError(f"{src} has no MCAP header record; it cannot be repaired")
                elif isinstance(record, Schema):
                    if record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                        channel_of_schema[record.id] = record
                elif isinstance(record, Channel):
                    if record.id in channel_ids:
                        continue
                    if record.schema_id and record.schema_id not in schema_ids:
                        pending_channels[record.id] = record
                        continue
                    channel_ids[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schema_ids.get(record.schema_id, 0),
                        dict(record.metadata),
                    )
                    topics[record.id] = record.topic
                    schema = channel_of_schema.get(record.schema_id)
                    types[record.topic] = schema.name if schema is not None else ""
                elif isinstance(record, Message):
                    channel = channel_ids.get(record.channel_id)
                    if channel is None:
                        continue
                    writer.add_message(channel, record.log_time, record.data, record.publish_time, record.sequence)
                    report.messages += 1
                    topic = topics[record.channel_id]
                    counts[topic] = counts.get(topic, 0) + 1
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = record.log_time if end is None else max(end, record.log_time)
                elif isinstance(record, Attachment):
                    writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type,
                                          record.data)
                    report.attachments += 1
                elif isinstance(record, Metadata):
                    if record.name == METADATA_NAME:
                        session_meta = dict(record.metadata)
                    else:
                        other_meta.append(record)
        if not started:
            raise SessionError(f"{src} ends before its MCAP header; nothing to repair")
        if pending_channels:
            report.problems.append(f"{len(pending_channels)} channel(s) without their schema were dropped")
        for record in other_meta:
            writer.add_metadata(record.name, dict(record.metadata))
            report.metadata += 1
        if session_meta is not None and session_meta.get("format") == SESSION_FORMAT:
            meta: Any = decode_metadata(session_meta)
            meta["topics"] = {t: {"type": types.get(t, ""), "count": n} for t, n in sorted(counts.items())}
            if start is not None and end is not None:
                meta["start_ns"], meta["end_ns"] = start, end
            info = dict(meta.get("info") or {})
            if not report.complete:
                info["repaired"] = f"rewritten from a damaged file ({src.name}); data after the damage is lost"
            meta["info"] = info
            writer.add_metadata(METADATA_NAME, encode_metadata(meta))
            report.metadata += 1
        elif session_meta is not None:
            writer.add_metadata(METADATA_NAME, session_meta)
            report.metadata += 1
        report.channels = len(channel_ids)
        writer.finish()  # type: ignore[no-untyped-call]
    except BaseException:
        out.close()
        dst.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    out.close()
    return report
