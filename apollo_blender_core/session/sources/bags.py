"""Open any bag as raw CDR messages: our sessions, bare MCAP, ROS 2 bag folders (sqlite3, mcap, split), ROS 1 bags.

:func:`open_bag` returns a :class:`BagSource`: its topics (ROS 2 type names, topics with a leading slash), an
iterator over ``(topic, log_time_ns, cdr_bytes)``, MCAP attachments and metadata records, a typestore that knows
every type in the bag (for per-message fallback decoding) and the problems met on the way.

Quirks handled:

- MCAP files are read in one linear pass (:mod:`.mcap_scan`), so a file whose writer was killed (no summary, a
  torn last chunk) yields every complete record, those inside the torn chunk included.
- ROS 2 folders are read file by file through rosbags' storage readers, not through ``metadata.yaml``: rosbags
  matches the QoS in ``metadata.yaml`` against the one stored in the files and iterates nothing when they differ
  (rosbag2_talker), and a folder whose recorder was SIGKILLed has no ``metadata.yaml`` at all.
- ROS 1 bags go through rosbags' rosbag1 reader with the noetic typestore as the base, because old bags embed a
  ``roslib/Header`` definition that AnyReader refuses; messages are converted to CDR, and the legacy
  ``tf/tfMessage`` becomes ``tf2_msgs/msg/TFMessage`` (identical layout).
"""

from __future__ import annotations

import re
import sqlite3
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session.sources.mcap_records import MAGIC as _MCAP_MAGIC
from apollo_blender_core.session.sources.mcap_records import (
    ChannelRecord,
    Handlers,
    MetadataRecord,
    SchemaRecord,
    TornFileError,
    read_summary,
)
from apollo_blender_core.session.sources.records import (
    DEFAULT_ROS2_DISTRO,
    RENAMED_TYPES,
    BagSource,
    BagTopic,
    Iterate,
    MessageRun,
    SourceItem,
    messages_until_damage,
    normalize_topic,
)

if TYPE_CHECKING:
    from tempfile import TemporaryDirectory

    from rosbags.interfaces import Qos

_ROSBAG1_MAGIC = b"#ROSBAG V2.0"
K = TypeVar("K")
V = TypeVar("V")


def open_bag(path: str | Path) -> BagSource:
    """Open a session, bare ``.mcap``, ROS 2 bag folder, single ``.db3`` or ROS 1 ``.bag``.

    Raises:
        SessionError: the path does not exist, is not a bag, or the bag is broken beyond reading.
    """
    path = Path(path)
    if not path.exists():
        raise SessionError(f"no such bag or session: {path}")
    if path.is_dir():
        return _open_rosbag2_folder(path)
    with open(path, "rb") as f:
        head = f.read(16)
    if head.startswith(_MCAP_MAGIC):
        return _open_mcap_files(path, [path], kind="mcap")
    if head.startswith(_ROSBAG1_MAGIC):
        from apollo_blender_core.session.sources.rosbag1 import open_rosbag1

        return open_rosbag1(path)
    if head.startswith(b"SQLite format 3"):
        return _open_sqlite_files(path, [path], distro=DEFAULT_ROS2_DISTRO)
    if path.name == "metadata.yaml":
        return _open_rosbag2_folder(path.parent)
    if not head:
        raise SessionError(f"{path} is empty (0 bytes): it is not a bag or session")
    raise SessionError(
        f"{path} is not a bag or session (it starts with {head[:8]!r}); give a .mcap file, a ROS 2 bag folder, "
        "a .db3 file or a ROS 1 .bag"
    )


# -- MCAP ---------------------------------------------------------------------------------------------------------


def _open_mcap_files(path: Path, files: list[Path], *, kind: str, distro: str = DEFAULT_ROS2_DISTRO) -> BagSource:
    """Read each file's summary (topics, attachments, metadata) when it has one; the messages are read lazily in
    one pass, which also picks up the records of files without a summary (a killed writer)."""
    source = BagSource(path=path, kind=kind, topics={}, distro=distro)
    indexed = [_read_mcap_summary(file, source) for file in files]
    if any(name.startswith("apollo_blender") for name in source.metadata):
        source.kind = "session"

    def iterate(wanted: Collection[str] | None, run_types: Collection[str]) -> Iterator[SourceItem]:
        for file, has_summary in zip(files, indexed, strict=True):
            yield from _iter_mcap_file(file, has_summary, source, wanted, run_types)

    source._iterate = iterate
    return source


def _read_mcap_summary(file: Path, source: BagSource) -> bool:
    """Fill ``source`` from the file's summary section; False when the file has none (or a damaged one: its
    records are then read in the linear pass)."""
    schemas: dict[int, SchemaRecord] = {}
    channels: list[ChannelRecord] = []
    attachments: dict[str, bytes] = {}
    metadata: list[MetadataRecord] = []
    handlers = Handlers(
        on_schema=lambda record: _keep_first(schemas, record.id, record),
        on_channel=channels.append,
        on_attachment=lambda record: _keep_first(attachments, record.name, record.data),
        on_metadata=metadata.append,
    )
    with open(file, "rb") as f:
        try:
            summary = read_summary(f, handlers)
        except TornFileError:
            return False
    if summary is None:
        return False
    for channel in channels:
        topic = _add_mcap_channel(channel, schemas, source)
        if topic is not None:
            announced = summary.channel_message_counts.get(channel.id, 0)
            source.topics[topic].expected += announced
            source.expected_messages += announced
    for name, data in attachments.items():
        source.attachments.setdefault(name, data)
    for record in metadata:
        _add_mcap_metadata(record, source)
    return True


def _keep_first(mapping: dict[K, V], key: K, value: V) -> None:
    mapping.setdefault(key, value)


def _add_mcap_metadata(record: MetadataRecord, source: BagSource) -> None:
    source.metadata[record.name] = dict(record.metadata)  # the last record of a name wins
    if source.on_metadata is not None:
        source.on_metadata(record.name, source.metadata[record.name])


def _add_mcap_channel(channel: ChannelRecord, schemas: dict[int, SchemaRecord], source: BagSource) -> str | None:
    """Register a channel's topic; returns the topic when its messages are to be read."""
    schema = schemas.get(channel.schema_id)
    topic = normalize_topic(channel.topic)
    if schema is None:
        return None  # a channel without schema: nothing we can decode
    msgtype = RENAMED_TYPES.get(schema.name, schema.name)
    if channel.message_encoding != "cdr":
        _note(source, f"topic {topic!r} is encoded as {channel.message_encoding!r}, not CDR: skipped")
        return None
    text = schema.data.decode("utf-8", errors="replace")
    if schema.encoding in ("ros2msg", "ros2idl") and text.strip():
        source._definitions.setdefault(msgtype, (schema.encoding, text))
    known = source.topics.get(topic)
    if known is None:
        msgdef = text if schema.encoding == "ros2msg" else ""
        source.topics[topic] = BagTopic(topic, msgtype, msgdef, channel.metadata.get("offered_qos_profiles", ""))
    elif known.msgtype != msgtype:
        _note(source, f"topic {topic!r} carries both {known.msgtype!r} and {msgtype!r}: only {known.msgtype!r} is read")
        return None
    return topic


def _note(source: BagSource, note: str) -> None:
    if note not in source.problems:
        source.problems.append(note)


def _iter_mcap_file(
    file: Path, has_summary: bool, source: BagSource, wanted: Collection[str] | None, run_types: Collection[str]
) -> Iterator[SourceItem]:
    from apollo_blender_core.session.sources.mcap_scan import ChannelRun, scan_mcap

    schemas: dict[int, SchemaRecord] = {}
    channel_topics: dict[int, BagTopic | None] = {}
    run_channels: set[int] = set()

    def on_channel(record: ChannelRecord) -> None:
        if record.id not in channel_topics:
            topic = _add_mcap_channel(record, schemas, source)
            channel_topics[record.id] = None if topic is None else source.topics[topic]
            if topic is not None and source.topics[topic].msgtype in run_types and (wanted is None or topic in wanted):
                run_channels.add(record.id)

    handlers = Handlers(
        on_schema=lambda record: _keep_first(schemas, record.id, record),
        on_channel=on_channel,
        on_attachment=lambda record: _keep_first(source.attachments, record.name, record.data),
        on_metadata=lambda record: _add_mcap_metadata(record, source),
    )
    bad_chunks: list[str] = []
    with open(file, "rb") as f:
        records = scan_mcap(f, handlers, read_attachments=not has_summary, on_bad_chunk=bad_chunks, runs=run_channels)
        try:
            for record in records:
                if isinstance(record, ChannelRun):
                    known = channel_topics[record.channel_id]
                    assert known is not None  # only channels with a topic are in run_channels
                    known.count += len(record.log_ns)
                    yield MessageRun(known.name, record.log_ns, record.rows)
                    continue
                channel_id, _, log_time, _, data = record
                known = channel_topics.get(channel_id)
                if known is None:
                    continue
                known.count += 1
                yield known.name, log_time, (data if wanted is None or known.name in wanted else b"")
        except TornFileError as exc:
            _note(source, f"{file.name} ends early or is damaged ({exc}): read every complete record before that; "
                  f"'apollo-blender session repair {file} OUT' rewrites a complete file")
        finally:
            source.problems.extend(f"{file.name}: {note}" for note in bad_chunks)


# -- ROS 2 folders and sqlite3 ------------------------------------------------------------------------------------


def _split_index(path: Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)$", path.stem)
    return (int(match.group(1)) if match else -1, path.name)


def _open_rosbag2_folder(path: Path) -> BagSource:
    problems: list[str] = []
    distro = DEFAULT_ROS2_DISTRO
    listed: list[Path] = []
    compression = ""
    meta_path = path / "metadata.yaml"
    if meta_path.exists():
        from ruamel.yaml import YAML
        from ruamel.yaml.error import YAMLError

        try:
            info = YAML(typ="safe").load(meta_path.read_text()) or {}
            bag_info = info.get("rosbag2_bagfile_information", {})
            # Bags before metadata version 5 (Foxy and older) name no distro and use Foxy's message layouts
            # (rcl_interfaces/Log, visualization_msgs/Marker differ from Humble's).
            version = bag_info.get("version", 0)
            default = "foxy" if isinstance(version, int) and version <= 4 else DEFAULT_ROS2_DISTRO
            distro = str(bag_info.get("ros_distro") or default)
            listed = [path / Path(x).name for x in bag_info.get("relative_file_paths", [])]
            compression = str(bag_info.get("compression_mode") or "").lower()
            compression = "" if compression == "none" else compression
            if compression and str(bag_info.get("compression_format") or "").lower() != "zstd":
                raise SessionError(
                    f"{path} is compressed with {bag_info.get('compression_format')!r} (mode {compression}); only "
                    "zstd is supported: decompress it first with 'ros2 bag convert'"
                )
        except (YAMLError, AttributeError, TypeError) as exc:
            problems.append(f"{meta_path} cannot be parsed ({exc}); read the storage files directly")
        missing = [p.name for p in listed if not p.exists()]
        if missing:
            problems.append(f"metadata.yaml lists files that are missing: {missing}; read the others")
    else:
        problems.append(
            f"{path} has no metadata.yaml (the recorder was probably killed): read its storage files directly"
        )
    keep: list[TemporaryDirectory[str]] = []
    compressed = sorted(p for p in path.iterdir() if p.suffixes[-2:] in ([".mcap", ".zstd"], [".db3", ".zstd"]))
    if compressed:  # rosbag2 "file" compression: each storage file zstd-compressed as a whole
        files = sorted(_decompress_files(compressed, keep), key=_split_index)
        compression = ""
    else:
        files = sorted((p for p in path.iterdir() if p.suffix in (".mcap", ".db3")), key=_split_index)
    if not files:
        ros1 = sorted((p for p in path.iterdir() if p.suffix == ".bag"), key=_split_index)
        if ros1:  # a folder of ROS 1 bags (rosbag record --split): one recording
            from apollo_blender_core.session.sources.rosbag1 import open_rosbag1

            return open_rosbag1(path, ros1)
        raise SessionError(
            f"{path} is a folder without .mcap, .db3 or .bag files: give a ROS 2 bag folder, a .mcap/.db3 file "
            "or a ROS 1 .bag"
        )
    if {p.suffix for p in files} == {".mcap"}:
        source = _open_mcap_files(path, files, kind="rosbag2", distro=distro)
    elif {p.suffix for p in files} == {".db3"}:
        source = _open_sqlite_files(path, files, distro=distro)
    else:
        raise SessionError(f"{path} mixes .mcap and .db3 files; read one storage format at a time")
    source.kind = "rosbag2" if source.kind != "session" else source.kind
    source.problems[:0] = problems
    source._keep.extend(keep)
    if compression == "message":  # rosbag2 "message" compression: each message zstd-compressed
        source._iterate = _decompressing(source._iterate)
    return source


def _decompress_files(files: list[Path], keep: list[TemporaryDirectory[str]]) -> list[Path]:
    """zstd-decompress ``x.mcap.zstd`` files into a temporary folder (kept alive in ``keep``)."""
    import tempfile

    import zstandard

    folder = tempfile.TemporaryDirectory(prefix="apollo_blender_zstd_")
    keep.append(folder)
    out = []
    for file in files:
        target = Path(folder.name) / file.name[: -len(".zstd")]
        try:
            with open(file, "rb") as src, open(target, "wb") as dst:
                zstandard.ZstdDecompressor().copy_stream(src, dst)
        except zstandard.ZstdError as exc:
            raise SessionError(f"{file} cannot be decompressed ({exc}): the file is damaged") from None
        out.append(target)
    return out


def _decompressing(iterate: Iterate | None) -> Iterate:
    """Messages compressed one by one: no runs (each message has its own compressed length)."""
    import zstandard

    assert iterate is not None

    def wrapped(wanted: Collection[str] | None, run_types: Collection[str]) -> Iterator[SourceItem]:
        decompressor = zstandard.ZstdDecompressor()
        for item in iterate(wanted, ()):  # no runs asked for: single messages only
            assert not isinstance(item, MessageRun)
            topic, stamp, data = item
            # decompressobj: frames written without their content size (rosbags, rosbag2) decode too
            yield topic, stamp, decompressor.decompressobj().decompress(data) if data else data

    return wrapped


def _open_sqlite_files(path: Path, files: list[Path], *, distro: str) -> BagSource:
    from rosbags.interfaces import ConnectionExtRosbag2, MessageDefinitionFormat
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    source = BagSource(path=path, kind="rosbag2", topics={}, distro=distro)
    readers = []
    scratch: list[TemporaryDirectory[str]] = []  # temporary folders holding WAL-merged copies, removed after reading
    for file in files:
        file = _merge_write_ahead_log(file, scratch, source.problems)
        try:
            reader = Reader(file)
            reader.open()
        except (ReaderError, sqlite3.Error) as exc:  # sqlite3.DatabaseError for a damaged file
            if isinstance(exc, ReaderError) and _is_empty_sqlite(file):
                continue
            raise SessionError(f"cannot read {file}: {exc}; the file is damaged or not a rosbag2 database") from None
        readers.append(reader)
        for conn in reader.connections:
            topic = normalize_topic(conn.topic)
            msgtype = conn.msgtype
            if conn.msgdef.format == MessageDefinitionFormat.MSG and conn.msgdef.data.strip():
                source._definitions.setdefault(msgtype, ("ros2msg", conn.msgdef.data))
            elif conn.msgdef.format == MessageDefinitionFormat.IDL and conn.msgdef.data.strip():
                source._definitions.setdefault(msgtype, ("ros2idl", conn.msgdef.data))
            ext = conn.ext
            assert isinstance(ext, ConnectionExtRosbag2)
            if ext.serialization_format != "cdr":
                source.problems.append(f"topic {topic!r} is serialized as {ext.serialization_format!r}: skipped")
                continue
            if topic not in source.topics:
                msgdef = conn.msgdef.data if conn.msgdef.format == MessageDefinitionFormat.MSG else ""
                source.topics[topic] = BagTopic(topic, msgtype, msgdef, _dump_qos(ext.offered_qos_profiles))

    def iterate(wanted: Collection[str] | None, run_types: Collection[str]) -> Iterator[SourceItem]:
        try:
            for reader in readers:
                conns = [c for c in reader.connections if normalize_topic(c.topic) in source.topics]
                if not conns:
                    continue
                stream = messages_until_damage(
                    reader.messages(conns), Path(str(reader.path)), source.problems, (sqlite3.Error, ReaderError)
                )
                for conn, stamp, data in stream:
                    topic = normalize_topic(conn.topic)
                    if source.topics[topic].msgtype != conn.msgtype:
                        continue
                    source.topics[topic].count += 1
                    yield topic, int(stamp), bytes(data) if wanted is None or topic in wanted else b""
        finally:
            for reader in readers:
                reader.close()
            for folder in scratch:
                folder.cleanup()

    source._iterate = iterate
    source.expected_messages = sum(c.msgcount for r in readers for c in r.connections)
    for conn in (c for r in readers for c in r.connections if normalize_topic(c.topic) in source.topics):
        source.topics[normalize_topic(conn.topic)].expected += conn.msgcount
    return source


def _merge_write_ahead_log(file: Path, scratch: list[TemporaryDirectory[str]], problems: list[str]) -> Path:
    """A database whose ``-wal`` file still holds data (the recorder was killed before a checkpoint): rosbags opens
    databases as immutable and would not see those messages, so merge them into a temporary copy first."""
    import shutil
    import tempfile

    wal = file.with_name(file.name + "-wal")
    if not wal.is_file() or wal.stat().st_size == 0:
        return file
    folder = tempfile.TemporaryDirectory(prefix="apollo_blender_wal_")
    scratch.append(folder)
    copy = Path(folder.name) / file.name
    shutil.copyfile(file, copy)
    shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
    try:
        with sqlite3.connect(copy) as db:
            db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        db.close()
    except sqlite3.Error as exc:
        problems.append(f"{file.name}: its write-ahead log cannot be merged ({exc}); read without it")
        return file
    problems.append(f"{file.name} had unmerged writes in {wal.name} (recorder killed?): read them too")
    return copy


def _is_empty_sqlite(file: Path) -> bool:
    try:
        with sqlite3.connect(f"file:{file}?mode=ro", uri=True) as db:
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.Error:
        return False
    return "messages" not in tables


def _dump_qos(profiles: list[Qos]) -> str:
    from rosbags.rosbag2.metadata import dump_qos_v8
    from ruamel.yaml.error import YAMLError

    try:
        return str(dump_qos_v8(profiles)) if profiles else ""
    except (AttributeError, YAMLError):  # values of unknown kinds: the QoS is informative only
        return ""
