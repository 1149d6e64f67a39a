"""``SessionWriter``: writes a session file (rosbag2-style MCAP + attachments + metadata), crash-safe.

Messages are stored as received (raw CDR). Chunks are LZ4-compressed and flushed to the file at least every
``flush_period_s`` (by the writing thread and by a small background timer, so a quiet topic is not held back),
and fsynced by the timer outside the lock (writers never wait for the disk), which means that after a SIGKILL
or power cut every complete chunk is readable (``read_session`` reads them,
``repair_session`` rewrites a complete file). ``close()`` writes the summary and indexes.

The writer is thread-safe: every public method takes one lock, so a recorder may call ``write`` from its writer
thread while another thread calls ``update_info`` or ``add_asset``.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any, TypeVar

from mcap.writer import CompressionType, Writer

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session.format import (
    MESSAGE_ENCODING,
    METADATA_NAME,
    PROFILE,
    SCHEMA_ENCODING,
    SESSION_FORMAT,
    SESSION_VERSION,
    SessionMetadata,
    TopicSummary,
    encode_metadata,
    media_type_for,
    qos_profiles_yaml,
)

T = TypeVar("T")

QosArg = str | Mapping[str, object] | list[Mapping[str, object]] | None


def library_identifier() -> str:
    """``apollo_blender <version>``, written into the MCAP header and the metadata record."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"apollo_blender {version('apollo_blender')}"
    except PackageNotFoundError:
        return "apollo_blender unknown"


def msgdef_for(msgtype: str) -> str:
    """The full ``ros2msg`` definition (with dependencies) of a type known to rosbags' ROS 2 typestore.

    Raises:
        SessionError: the type is unknown; pass ``msgdef=`` explicitly.
    """
    from rosbags.typesys import Stores, TypesysError, get_typestore

    store = get_typestore(getattr(Stores, "ROS2_KILTED", Stores.LATEST))
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except (KeyError, TypesysError):  # which one depends on the type
        raise SessionError(
            f"no message definition known for {msgtype!r}: pass msgdef= (the full .msg text with its "
            "dependencies, as rosbag2 stores it) to add_topic"
        ) from None
    return text


class SessionWriter:
    """Write a session file.

    Args:
        path: the ``.mcap`` file to create (its folder must exist; an existing file is replaced).
        flush_period_s: longest time a written message waits in memory before its chunk reaches the file.

    Raises:
        SessionError: the file cannot be created.

    Example::

        with SessionWriter("run.mcap") as writer:
            cid = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
            writer.write(cid, raw_cdr, stamp_ns)
    """

    def __init__(self, path: str | os.PathLike[str], *, flush_period_s: float = 1.0) -> None:
        if not flush_period_s > 0:
            raise SessionError(f"flush_period_s must be > 0 seconds, got {flush_period_s!r}")
        self.path = Path(path)
        self.flush_period_s = float(flush_period_s)
        try:
            self._file: IO[bytes] = open(self.path, "wb")
        except OSError as exc:
            raise SessionError(
                f"cannot create session file {self.path}: {exc.strerror or exc}; choose a writable path"
            ) from None
        self._lock = threading.RLock()
        self._closed = False
        self._failed: str | None = None
        self._writer = Writer(self._file, chunk_size=1024 * 1024, compression=CompressionType.LZ4)
        self._schemas: dict[tuple[str, str], int] = {}
        self._topics: dict[str, tuple[int, str]] = {}
        self._channel_topics: dict[int, str] = {}
        self._counts: dict[int, int] = {}
        self._assets: set[str] = set()
        self._info: dict[str, Any] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._pending_since: float | None = None  # monotonic time of the oldest message not yet on disk
        self._unsynced = False  # flushed to the OS but not yet fsynced
        self._library = library_identifier()
        self._created_ns = time.time_ns()
        try:
            self._guard(lambda: self._writer.start(profile=PROFILE, library=self._library))
            self._write_metadata()
            self._guard(self._flush_to_disk)
            self._guard(self._flush_to_disk_file)
        except SessionError:
            self._file.close()
            raise
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._flush_periodically, name="session-writer-flush", daemon=True)
        self._timer.start()

    # -- public API -------------------------------------------------------------------------------------------

    def add_topic(self, topic: str, msgtype: str, *, msgdef: str | None = None, qos: QosArg = None) -> int:
        """Register a topic and return its channel id for :meth:`write`.

        Args:
            topic: topic name, e.g. ``/joint_states``.
            msgtype: ROS 2 type name, e.g. ``sensor_msgs/msg/JointState``.
            msgdef: full ``ros2msg`` text with dependencies; generated from rosbags' typestore when None.
            qos: the publishers' QoS (``offered_qos_profiles``): YAML text, a profile dict or a list of them.

        Returns:
            the channel id. Adding the same topic with the same type again returns the same id.

        Raises:
            SessionError: the topic was already added with another type, or the type is unknown and no
                ``msgdef`` was given.
        """
        with self._lock:
            self._check_open()
            if topic in self._topics:
                channel_id, known_type = self._topics[topic]
                if known_type != msgtype:
                    raise SessionError(
                        f"topic {topic!r} was added as {known_type!r} and now as {msgtype!r}: one type per topic"
                    )
                return channel_id
            if "/msg/" not in msgtype:
                raise SessionError(f"message type {msgtype!r} is not a ROS 2 name: write it like 'std_msgs/msg/String'")
            try:
                qos_text = qos_profiles_yaml(qos)
            except (ValueError, TypeError) as exc:
                raise SessionError(f"topic {topic!r}: {exc}") from None
            key = (msgtype, msgdef or "")
            schema_id = self._schemas.get(key)
            if schema_id is None:
                text = msgdef if msgdef is not None else msgdef_for(msgtype)
                schema_id = self._guard(lambda: self._writer.register_schema(msgtype, SCHEMA_ENCODING, text.encode()))
                self._schemas[key] = schema_id
            channel_id = self._guard(
                lambda: self._writer.register_channel(
                    topic, MESSAGE_ENCODING, schema_id, metadata={"offered_qos_profiles": qos_text}
                )
            )
            self._topics[topic] = (channel_id, msgtype)
            self._channel_topics[channel_id] = topic
            self._counts[channel_id] = 0
            return int(channel_id)

    def write(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one message (raw CDR as received) to a channel from :meth:`add_topic`.

        Raises:
            SessionError: unknown channel, closed writer, or the file cannot be written (disk full, ...).
        """
        with self._lock:
            self._check_open()
            count = self._counts.get(channel_id)
            if count is None:
                raise SessionError(f"unknown channel id {channel_id}: use the id add_topic returned")
            log_time_ns = int(log_time_ns)
            self._guard(
                lambda: self._writer.add_message(
                    channel_id,
                    log_time_ns,
                    bytes(data),
                    log_time_ns if publish_time_ns is None else int(publish_time_ns),
                    sequence=count & 0xFFFFFFFF,
                )
            )
            self._counts[channel_id] = count + 1
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            if self._end_ns is None or log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
            now = time.monotonic()
            if self._pending_since is None:
                self._pending_since = now
            elif now - self._pending_since >= self.flush_period_s:
                self._guard(self._flush_to_disk)

    def add_asset(self, uri: str, data: bytes, *, log_time_ns: int | None = None) -> bool:
        """Embed a mesh/texture file as an MCAP attachment named by its original ``uri`` (each URI once).

        Returns:
            True when written, False when this URI was already embedded.
        """
        with self._lock:
            self._check_open()
            if not uri:
                raise SessionError("an asset needs a non-empty URI (e.g. 'package://ur_description/meshes/x.dae')")
            if uri in self._assets:
                return False
            stamp = time.time_ns() if log_time_ns is None else int(log_time_ns)
            self._guard(lambda: self._writer.add_attachment(stamp, stamp, uri, media_type_for(uri), bytes(data)))
            self._assets.add(uri)
            return True

    def has_asset(self, uri: str) -> bool:
        """Whether ``uri`` is already embedded."""
        with self._lock:
            return uri in self._assets

    def update_info(self, **fields: object) -> None:
        """Merge free-form JSON-serialisable fields into the metadata (``robot_name``, ``missing_meshes``,
        ``dropped``, ...) and write the updated metadata record at once (so it survives a crash)."""
        with self._lock:
            self._check_open()
            self._info.update(fields)
            self._write_metadata()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        with self._lock:
            return {self._channel_topics[cid]: n for cid, n in self._counts.items()}

    def flush(self) -> None:
        """Write the chunk in progress to disk now."""
        with self._lock:
            self._check_open()
            self._guard(self._flush_to_disk)

    def close(self) -> None:
        """Write the final metadata, summary and indexes, and close the file. Safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._timer.join(timeout=5.0)
        with self._lock:
            try:
                if self._failed is None:
                    self._write_metadata()
                    self._guard(self._writer.finish)
                    self._guard(self._flush_to_disk_file)
            finally:
                with contextlib.suppress(OSError):
                    self._file.close()
            if self._failed is not None:
                raise SessionError(self._failed)

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:  # keep the original error; still try to leave a complete file behind
            with contextlib.suppress(SessionError):
                self.close()

    # -- internals --------------------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise SessionError(f"session writer for {self.path} is closed")
        if self._failed is not None:
            raise SessionError(self._failed)

    def _guard(self, action: Callable[[], T]) -> T:
        """Run a write; an OSError (disk full, file gone) becomes a SessionError and stops further writes."""
        try:
            return action()
        except OSError as exc:
            self._failed = (
                f"cannot write session file {self.path}: {exc.strerror or exc}; what was flushed before is kept "
                f"(run 'apollo-blender session repair {self.path} OUT' to make it complete)"
            )
            raise SessionError(self._failed) from None

    def _metadata(self) -> SessionMetadata:
        topics: dict[str, TopicSummary] = {
            topic: {"type": msgtype, "count": self._counts[cid]} for topic, (cid, msgtype) in self._topics.items()
        }
        meta: SessionMetadata = {
            "format": SESSION_FORMAT,
            "version": SESSION_VERSION,
            "library": self._library,
            "created_ns": self._created_ns,
            "topics": topics,
            "info": dict(self._info),
        }
        if isinstance(self._info.get("robot_name"), str):
            meta["robot_name"] = self._info["robot_name"]
        if self._start_ns is not None and self._end_ns is not None:
            meta["start_ns"] = self._start_ns
            meta["end_ns"] = self._end_ns
        return meta

    def _write_metadata(self) -> None:
        record = encode_metadata(self._metadata())
        self._guard(lambda: self._writer.add_metadata(METADATA_NAME, record))

    def _flush_to_disk(self) -> None:
        """Finish the open chunk and hand it to the OS (enough to survive a killed process); the fsync that
        survives a power cut is done by the timer thread outside the lock, so writers never wait for the disk."""
        self._writer.flush()  # type: ignore[no-untyped-call]
        self._file.flush()
        self._pending_since = None
        self._unsynced = True

    def _flush_to_disk_file(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())
        self._unsynced = False

    def _flush_periodically(self) -> None:
        interval = min(self.flush_period_s / 4.0, 0.25)
        while not self._stop.wait(interval):
            with self._lock:
                if self._closed or self._failed is not None:
                    return
                if self._pending_since is not None and time.monotonic() - self._pending_since >= self.flush_period_s:
                    try:
                        self._guard(self._flush_to_disk)
                    except SessionError:
                        return  # reported to the next caller of write()/close()
                fd = self._file.fileno() if self._unsynced else None
                self._unsynced = False
            if fd is not None:
                try:
                    os.fsync(fd)
                except OSError as exc:  # the next write or close reports it
                    with self._lock:
                        self._failed = self._failed or f"cannot write session file {self.path}: {exc.strerror}"
                    return
