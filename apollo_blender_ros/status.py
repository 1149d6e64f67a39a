"""Counting what the recorder received and wrote, the ``max_duration_s`` window, and the one-line status and exit
summary (pure Python).

The executor thread only bumps integers (:meth:`RecordingStats.received`); rates are computed when a status line
is formatted, from the counts at the previous line.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class TopicCounter:
    """Counts of one topic."""

    msgtype: str
    received: int = 0
    written: int = 0
    dropped: int = 0  # arrived but not written (queue full, or the file failed)
    dds_lost: int = 0  # reported lost by DDS before reaching the recorder (best-effort gaps)
    first_ns: int | None = None  # receive time of the first and last written message
    last_ns: int | None = None
    _received_at_last_status: int = 0

    def mean_rate_hz(self) -> float:
        """Messages per second between the first and the last written message (0 for fewer than two)."""
        if self.first_ns is None or self.last_ns is None or self.last_ns <= self.first_ns or self.written < 2:
            return 0.0
        return (self.written - 1) / ((self.last_ns - self.first_ns) / 1e9)


@dataclass
class RecordingStats:
    """Per-topic counters and the loss totals of a recording."""

    topics: dict[str, TopicCounter] = field(default_factory=dict)
    assets_embedded: int = 0
    asset_bytes: int = 0
    missing_assets: list[str] = field(default_factory=list)
    _last_status_s: float | None = None

    def add_topic(self, topic: str, msgtype: str) -> TopicCounter:
        counter = self.topics.get(topic)
        if counter is None:
            counter = self.topics[topic] = TopicCounter(msgtype)
        return counter

    @property
    def received(self) -> int:
        return sum(c.received for c in self.topics.values())

    @property
    def written(self) -> int:
        return sum(c.written for c in self.topics.values())

    @property
    def dropped(self) -> int:
        return sum(c.dropped for c in self.topics.values())

    @property
    def dds_lost(self) -> int:
        return sum(c.dds_lost for c in self.topics.values())


@dataclass
class DurationLimit:
    """``max_duration_s``, counted from the first message received: messages later than that are refused, so the
    recorded span (first to last receive time) never exceeds the limit. ``limit_ns`` 0 admits everything."""

    limit_ns: int
    first_ns: int | None = None

    def admits(self, now_ns: int) -> bool:
        """Whether a message received at ``now_ns`` belongs to the recording (the first one starts the window)."""
        if self.first_ns is None:
            self.first_ns = now_ns
        return not self.expired(now_ns)

    def expired(self, now_ns: int) -> bool:
        """Whether the window has closed by ``now_ns`` (never before the first message, never without a limit)."""
        return bool(self.limit_ns) and self.first_ns is not None and now_ns - self.first_ns > self.limit_ns


def format_rate(hz: float) -> str:
    """``1.00 kHz``, ``30.0 Hz``, ``0.5 Hz``."""
    if hz >= 1000.0:
        return f"{hz / 1000.0:.2f} kHz"
    if hz >= 10.0:
        return f"{hz:.0f} Hz"
    return f"{hz:.1f} Hz"


def format_bytes(size: int) -> str:
    """``812 B``, ``3.4 MB``, ``1.20 GB`` (powers of 1000, like ``ros2 bag info``... and disks)."""
    if size < 1000:
        return f"{size} B"
    for unit, scale in (("kB", 1e3), ("MB", 1e6), ("GB", 1e9)):
        if size < scale * 1000 or unit == "GB":
            value = size / scale
            return f"{value:.1f} {unit}" if value < 100 else f"{value:.0f} {unit}"
    return f"{size} B"  # pragma: no cover - loop always returns


def status_line(stats: RecordingStats, *, elapsed_s: float, now_s: float, queued: int, file_bytes: int) -> str:
    """One line: elapsed time, per-topic count and rate since the last line, queue depth, loss and file size.

    Example: ``rec 12.0 s | /joint_states 12000 @ 1.00 kHz | /markers 360 @ 30 Hz | queue 0 | lost 0 | 3.4 MB``
    """
    span = None if stats._last_status_s is None else now_s - stats._last_status_s
    if span is None or span <= 0:
        span = elapsed_s
    parts = [f"rec {elapsed_s:.1f} s"]
    for topic in sorted(stats.topics):
        counter = stats.topics[topic]
        rate = (counter.received - counter._received_at_last_status) / span if span > 0 else 0.0
        counter._received_at_last_status = counter.received
        parts.append(f"{topic} {counter.received} @ {format_rate(rate)}")
    if not stats.topics:
        parts.append("waiting for publishers")
    parts.append(f"queue {queued}")
    parts.append(f"lost {stats.dropped}")
    if stats.dds_lost:
        parts.append(f"dds lost {stats.dds_lost}")
    parts.append(format_bytes(file_bytes))
    stats._last_status_s = now_s
    return " | ".join(parts)


def summary_lines(
    stats: RecordingStats,
    *,
    path: str,
    elapsed_s: float,
    file_bytes: int,
    never_seen: list[str],
    error: str | None,
    stopped_by: str | None = None,
) -> list[str]:
    """The exit summary: one line per topic (count, mean rate, loss), assets, missing files and the outcome."""
    head = "recording FAILED" if error else "recording complete"
    why = f", stopped by {stopped_by}" if stopped_by and not error else ""
    lines = [f"{head}: {path} ({format_bytes(file_bytes)}, {elapsed_s:.1f} s{why})"]
    width = max((len(t) for t in stats.topics), default=0)
    for topic in sorted(stats.topics):
        c = stats.topics[topic]
        rate = c.mean_rate_hz()
        loss = f", LOST {c.dropped}" if c.dropped else ""
        loss += f", DDS lost {c.dds_lost}" if c.dds_lost else ""
        lines.append(f"  {topic:<{width}}  {c.written:>8} msgs  {format_rate(rate):>9}  {c.msgtype}{loss}")
    if not stats.topics:
        lines.append("  no topic was recorded (no publisher of a requested topic appeared)")
    lines.append(f"  assets: {stats.assets_embedded} files embedded ({format_bytes(stats.asset_bytes)})")
    if stats.missing_assets:
        shown = ", ".join(stats.missing_assets[:5]) + (" ..." if len(stats.missing_assets) > 5 else "")
        lines.append(f"  missing assets ({len(stats.missing_assets)}): {shown}")
    if never_seen:
        lines.append(f"  never published: {', '.join(never_seen)}")
    lost = stats.dropped
    lines.append(f"  lost: {lost} messages (writer queue full)" if lost else "  lost: 0 messages")
    if stats.dds_lost:
        lines.append(f"  lost before the recorder: {stats.dds_lost} messages (reported by DDS)")
    if error:
        lines.append(f"  error: {error}")
    return lines
