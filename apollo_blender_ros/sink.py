"""The recorder's disk side: a bounded queue between the ROS callbacks and a writer thread, plus an asset thread
that embeds the meshes of every new robot_description (pure Python, no rclpy).

Subscription callbacks only append ``(channel, bytes, receive_time_ns)`` to a deque (a few hundred ns), so disk
writes never stall the executor. When the queue is full the message is dropped and counted per topic: loss is
reported, never silent. A write that fails (disk full, file too large) stops the recording: :attr:`failed` says
why and what was written before stays readable.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

from apollo_blender_core.errors import ApolloBlenderError, SessionError
from apollo_blender_core.session.assets import AssetCollector, description_uris
from apollo_blender_core.session.decode.string_msg import decode_string_cdr, robot_name_of
from apollo_blender_ros.status import RecordingStats, TopicCounter


class SessionWriterLike(Protocol):
    """What the sink needs of :class:`apollo_blender_core.session.SessionWriter`."""

    def add_topic(self, topic: str, msgtype: str, *, msgdef: str | None = None, qos: Any = None) -> int: ...
    def write(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None: ...
    def add_asset(self, uri: str, data: bytes, *, log_time_ns: int | None = None) -> bool: ...
    def update_info(self, **fields: Any) -> None: ...
    def close(self) -> None: ...


class SessionSink:
    """Queue, writer thread and asset thread in front of a session writer.

    Args:
        writer: the open session writer (closed by :meth:`close`).
        stats: counters shared with the status line.
        queue_size: most messages waiting for the disk before new ones are dropped (and counted).
        queue_bytes: most bytes waiting for the disk (the bound that matters for large MarkerArrays, point
            clouds and images); a message that would pass it is dropped.
        assets: resolves and embeds meshes; None to embed nothing (``embed_meshes:=false``).
        log: called with warnings and info lines (the node's logger).
    """

    def __init__(
        self,
        writer: SessionWriterLike,
        stats: RecordingStats,
        *,
        queue_size: int = 200_000,
        queue_bytes: int = 512_000_000,
        assets: AssetCollector | None = None,
        log: Callable[[str], None] = print,
    ) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        self.writer = writer
        self.stats = stats
        self.queue_size = queue_size
        self.queue_bytes = queue_bytes
        # queued bytes = enqueued - written; each counter has a single writer thread, so no lock is needed
        self._enqueued_bytes = [0]
        self._written_bytes = [0]
        self.assets = assets
        self.log = log
        self.failed: str | None = None
        self.descriptions = 0
        self._queue: deque[tuple[int, bytes, int, TopicCounter]] = deque()
        self._description_channels: set[int] = set()
        self._descriptions: deque[str] = deque()
        self._stop = threading.Event()
        self._wake_assets = threading.Event()
        self._writer_thread = threading.Thread(target=self._write_loop, name="recorder-writer", daemon=True)
        self._asset_thread = threading.Thread(target=self._asset_loop, name="recorder-assets", daemon=True)
        self._writer_thread.start()
        self._asset_thread.start()

    @property
    def queued(self) -> int:
        """Messages waiting for the writer thread."""
        return len(self._queue)

    @property
    def queued_bytes(self) -> int:
        """Bytes waiting for the writer thread."""
        return self._enqueued_bytes[0] - self._written_bytes[0]

    def add_topic(
        self, topic: str, msgtype: str, *, qos: Any = None, robot_description: bool = False, msgdef: str | None = None
    ) -> Callable[[bytes], None]:
        """Register ``topic`` in the session and return the subscription callback that queues its raw messages.

        Raises:
            SessionError: the session writer refused the topic (unknown type definition, writer failed).
        """
        channel = self.writer.add_topic(topic, msgtype, qos=qos, msgdef=msgdef)
        counter = self.stats.add_topic(topic, msgtype)
        if robot_description:
            self._description_channels.add(channel)
        queue = self._queue
        limit, byte_limit = self.queue_size, self.queue_bytes
        enqueued, written = self._enqueued_bytes, self._written_bytes
        now_ns = time.time_ns

        def on_message(data: bytes) -> None:
            counter.received += 1
            if len(queue) >= limit or enqueued[0] - written[0] + len(data) > byte_limit:
                counter.dropped += 1
                return
            enqueued[0] += len(data)
            queue.append((channel, data, now_ns(), counter))

        return on_message

    def close(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, finish the assets, write the loss figures and close the session file.

        Raises:
            SessionError: the session could not be completed (the reason is also in :attr:`failed`).
        """
        self._stop.set()
        self._wake_assets.set()
        self._writer_thread.join(timeout_s)
        self._asset_thread.join(timeout_s)
        if self.failed is None:
            try:
                self.writer.update_info(**self.loss_info())
            except ApolloBlenderError as exc:
                self.failed = str(exc)
        try:
            self.writer.close()
        except ApolloBlenderError as exc:
            if self.failed is None:
                self.failed = str(exc)
            raise

    def loss_info(self) -> dict[str, Any]:
        """The metadata fields that report loss: ``dropped`` (total), ``dropped_per_topic`` and
        ``dds_lost_per_topic`` (gaps DDS reported before the messages reached the recorder)."""
        per_topic = {t: c.dropped for t, c in self.stats.topics.items() if c.dropped}
        dds = {t: c.dds_lost for t, c in self.stats.topics.items() if c.dds_lost}
        return {"dropped": self.stats.dropped, "dropped_per_topic": per_topic, "dds_lost_per_topic": dds}

    # -- threads ----------------------------------------------------------------------------------------------

    def _write_loop(self) -> None:
        queue = self._queue
        write = self.writer.write
        while True:
            if not queue:
                if self._stop.is_set():
                    return
                self._stop.wait(0.01)
                continue
            channel, data, stamp_ns, counter = queue.popleft()
            self._written_bytes[0] += len(data)
            if self.failed is not None:
                counter.dropped += 1  # the file is gone: what is still queued is lost, and counted
                continue
            try:
                write(channel, data, stamp_ns)
            except ApolloBlenderError as exc:
                self.failed = str(exc)
                counter.dropped += 1
                continue
            counter.written += 1
            if counter.first_ns is None:
                counter.first_ns = stamp_ns
            counter.last_ns = stamp_ns
            if channel in self._description_channels:
                self._queue_description(data)

    def _queue_description(self, data: bytes) -> None:
        try:
            text = decode_string_cdr(data)
        except ValueError as exc:
            self.log(f"warning: robot_description message could not be decoded: {exc}")
            return
        self.descriptions += 1
        name = robot_name_of(text)
        if name:
            try:
                self.writer.update_info(robot_name=name)
            except ApolloBlenderError as exc:
                self.failed = self.failed or str(exc)
        if self.assets is not None:
            self._descriptions.append(text)
            self._wake_assets.set()

    def _asset_loop(self) -> None:
        while True:
            self._wake_assets.wait(0.5)
            self._wake_assets.clear()
            while self._descriptions and self.failed is None:
                self._embed_assets(self._descriptions.popleft())
            if self._stop.is_set() and not self._writer_thread.is_alive() and not self._descriptions:
                return

    def _embed_assets(self, urdf_xml: str) -> None:
        assert self.assets is not None
        started = time.monotonic()
        try:
            uris = description_uris(urdf_xml)
        except SessionError as exc:
            self.log(f"warning: robot_description is not a URDF, no meshes embedded: {exc}")
            return
        try:
            report = self.assets.collect_uris(uris, lambda uri, data: self.writer.add_asset(uri, data))
        except ApolloBlenderError as exc:
            self.failed = self.failed or str(exc)
            return
        self.stats.assets_embedded += len(report.embedded)
        self.stats.asset_bytes += report.embedded_bytes
        for uri in report.missing:
            self.log(f"warning: mesh not found: {uri} (not embedded; add its package to package_paths)")
            if uri not in self.stats.missing_assets:
                self.stats.missing_assets.append(uri)
        try:
            self.writer.update_info(missing_meshes=list(self.stats.missing_assets))
        except ApolloBlenderError as exc:
            self.failed = self.failed or str(exc)
        self.log(
            f"robot_description #{self.descriptions}: embedded {len(report.embedded)} files "
            f"({report.embedded_bytes / 1e6:.1f} MB), {report.already} already embedded, {len(report.missing)} "
            f"missing, in {time.monotonic() - started:.2f} s"
        )
