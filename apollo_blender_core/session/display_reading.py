"""Display topics read from a bag (pure): every message of a display type (point clouds, scans, maps, poses,
camera messages, planned trajectories) decoded with :func:`~.decode.display_decoders.decode_display` into one
:class:`DisplayMessages` per topic, while the bag is read once with everything else.

:class:`DisplayCollector` taps a message source (:meth:`~DisplayCollector.tap`): display messages are decoded as
they pass and every message goes on to the reader unchanged. So that memory stays bounded on long logs, the
thinning the display planners would do anyway happens here, before a message is kept (see :class:`DisplayLimits`):

1. ``time_stride_s``: at most one message per stride of log time (the first of each stride from the topic's first
   message), as the planners keep them; the others are not even decoded.
2. Point clouds and scans: at most ``max_points_per_message`` points of each message, evenly spaced through it, the
   planner's own choice when it voxelizes nothing (with voxels on, whole messages are kept: the planner voxelizes
   in the fixed frame). Then, when the points the topic would keep pass ``max_points_per_topic`` (projected from
   the messages read so far over the topic's message count), only every k-th message is kept, k growing as needed.
3. Images and maps: at most ``2 * max_versions`` messages, evenly spread over the topic (every k-th, k doubling),
   from which the planner picks its versions.

Every message decoded is checked with the display rule (:func:`~.decode.display_decoders.decode_shown`, see
:mod:`.decode.checks`). A message that does not decode (:class:`~.decode.cdr_cursor.MalformedMessageError`) or
cannot be shown (:class:`~.decode.checks.NotShownError`) is skipped and counted; one line per topic in the problems
says how many and the first reason, and one more the first change the rule made (a quaternion normalised, a cloud's
points dropped).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.session.decode.camera import COMPRESSED_IMAGE_TYPE, IMAGE_TYPE
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.display_decoders import DISPLAY_DECODERS, SCAN_TYPES, decode_shown
from apollo_blender_core.session.decode.occupancy import OCCUPANCY_GRID_TYPE
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE
from apollo_blender_core.session.sources.records import MessageRun, MessageSource, SourceItem

POINT_TYPES = frozenset({POINT_CLOUD2_TYPE, *SCAN_TYPES})
VERSIONED_TYPES = frozenset({IMAGE_TYPE, COMPRESSED_IMAGE_TYPE, OCCUPANCY_GRID_TYPE})
_BUDGET_FILL = 0.9  # thinning aims at this share of the points budget, leaving room for larger messages


@dataclass(frozen=True)
class DisplayMessages:
    """The decoded messages of one topic (``session.decode.display_decoders.decode_display`` output), in any order.

    Attributes:
        log_times_ns: (n,) int64 log time of each message.
        messages: n decoded messages (``PointCloud``, ``LaserScan``, ``Path``, ...), matching ``log_times_ns``.
        received: messages the topic had in the source (before any thinning); 0 when not known.
        size_bytes: CDR bytes of all of them; 0 when not known.
        checked: messages decoded and checked with the display rule (the others were thinned out unread).
        skipped: of those, messages that do not decode or cannot be shown; ``skip_reason`` the first one's reason.
    """

    topic: str
    msgtype: str
    log_times_ns: NDArray[np.int64]
    messages: Sequence[Any]
    received: int = 0
    size_bytes: int = 0
    checked: int = 0
    skipped: int = 0
    skip_reason: str = ""

    def __post_init__(self) -> None:
        times = np.asarray(self.log_times_ns, dtype=np.int64).reshape(-1)
        if times.size != len(self.messages):
            raise ReplayError(f"display topic {self.topic}: {times.size} log times for {len(self.messages)} "
                              "messages (expected one log time per message)")
        object.__setattr__(self, "log_times_ns", times)


@dataclass(frozen=True)
class DisplayLimits:
    """How much of a display topic is kept while reading (the planning ``DisplayOptions`` of the same names).

    ``voxels``: the planner voxelizes points (then whole messages are kept, and the topic budget counts at most
    ``max_points_per_message`` per message).
    """

    time_stride_s: float = 0.0
    max_points_per_message: int = 20_000
    max_points_per_topic: int = 10_000_000
    max_versions: int = 16
    voxels: bool = False


@dataclass(frozen=True)
class DisplayReading:
    """Which display topics a read keeps, and how much of each.

    Attributes:
        topics: only these topics (None: every topic of ``types``).
        hidden: never these topics.
        types: the message types read (default: every type with a decoder).
        limits: the limits of every topic, except those in ``topic_limits``.
        first_only: keep only each topic's first message that can be shown, but decode and check every message
            (without thinning): enough to describe a topic and count what replay would skip (``apollo-blender
            info``).
    """

    topics: frozenset[str] | None = None
    hidden: frozenset[str] = frozenset()
    types: frozenset[str] = frozenset(DISPLAY_DECODERS)
    limits: DisplayLimits = DisplayLimits()
    topic_limits: Mapping[str, DisplayLimits] = field(default_factory=dict)
    first_only: bool = False

    def wants(self, topic: str, msgtype: str) -> bool:
        return msgtype in self.types and (self.topics is None or topic in self.topics) and topic not in self.hidden


class _TopicCollector:
    """One topic's kept messages, thinned as they arrive (see the module docstring)."""

    def __init__(self, topic: str, msgtype: str, expected: int, limits: DisplayLimits, first_only: bool) -> None:
        self.topic, self.msgtype, self.expected, self.limits = topic, msgtype, expected, limits
        self.first_only = first_only
        self.received = self.size_bytes = self.skipped = self.checked = 0
        self.first_error = self.first_note = ""
        self.notes = 0
        self.strided = 0  # messages left by the time stride
        self.every = 1  # of those, every k-th is decoded
        self.last_bucket: int | None = None
        self.first_ns: int | None = None
        self.log_times: list[int] = []
        self.messages: list[Any] = []
        self.positions: list[int] = []  # place of each kept message among the strided ones
        self.points = 0

    def add(self, log_ns: int, data: bytes) -> None:
        self.received += 1
        self.size_bytes += len(data)
        if self.first_only:
            message = self._check(data)
            if message is not None and not self.messages:
                self.log_times.append(log_ns)
                self.messages.append(message)
            return
        stride_ns = round(self.limits.time_stride_s * 1e9)
        if stride_ns > 0:
            if self.first_ns is None:
                self.first_ns = log_ns
            bucket = (log_ns - self.first_ns) // stride_ns
            if bucket == self.last_bucket:
                return
            self.last_bucket = bucket
        position = self.strided
        self.strided += 1
        if position % self.every:
            return
        message = self._check(data)
        if message is None:
            return
        self.log_times.append(log_ns)
        self.messages.append(message)
        self.positions.append(position)
        if self.msgtype in POINT_TYPES:
            self.points += min(len(message.points), self.limits.max_points_per_message)
            self._fit_points_budget()
        elif self.msgtype in VERSIONED_TYPES and len(self.messages) > 2 * self.limits.max_versions:
            self._keep_every(self.every * 2)

    def _check(self, data: bytes) -> Any:
        """The message as shown (with at most ``max_points_per_message`` points unless the planner voxelizes),
        or None when it does not decode or cannot be shown (counted)."""
        cap = 0 if self.limits.voxels or self.msgtype not in POINT_TYPES else self.limits.max_points_per_message
        self.checked += 1
        try:
            checked = decode_shown(self.msgtype, data, cap)
        except MalformedMessageError as error:
            self.skipped += 1
            self.first_error = self.first_error or str(error)
            return None
        if checked.note:
            self.notes += 1
            self.first_note = self.first_note or checked.note
        return checked.message

    def _fit_points_budget(self) -> None:
        budget = _BUDGET_FILL * self.limits.max_points_per_topic
        expected = self.expected if self.expected >= self.received else 2 * self.received  # unknown: as many again
        while self.messages:  # each pass at least halves the projection of the messages kept
            mean = self.points / len(self.messages)
            projected = mean * self.strided * expected / self.received / self.every
            if projected <= budget:
                return
            self._keep_every(self.every * max(2, math.ceil(projected / budget)))

    def _keep_every(self, every: int) -> None:
        self.every = every
        kept = [i for i, position in enumerate(self.positions) if position % every == 0]
        self.log_times = [self.log_times[i] for i in kept]
        self.messages = [self.messages[i] for i in kept]
        self.positions = [self.positions[i] for i in kept]
        if self.msgtype in POINT_TYPES:
            self.points = sum(min(len(m.points), self.limits.max_points_per_message) for m in self.messages)

    def result(self) -> DisplayMessages:
        return DisplayMessages(self.topic, self.msgtype, np.array(self.log_times, dtype=np.int64), self.messages,
                               self.received, self.size_bytes, self.checked, self.skipped, self.first_error)

    def problems(self) -> list[str]:
        out = []
        line = skipped_line(self.topic, self.msgtype, self.skipped, self.checked, self.first_error)
        if line:
            out.append(line)
        if self.notes:
            out.append(f"{self.topic}: {self.first_note}; {self.notes} of {self.checked} message(s) read needed it")
        if self.every > 1 and self.msgtype in POINT_TYPES:
            out.append(f"{self.topic}: 1 message in {self.every} is kept while reading ({len(self.messages)} of "
                       f"{self.received}) to stay within max_points_per_topic={self.limits.max_points_per_topic}; "
                       "lower max_points_per_message, set a voxel size or a time stride to keep more messages")
        return out


def skipped_line(topic: str, msgtype: str, skipped: int, checked: int, reason: str) -> str:
    """The one line that tells how many messages of a topic are skipped and why the first was ("" when none)."""
    if not skipped:
        return ""
    return (f"{topic}: {skipped} of {checked} {msgtype} message(s) read are skipped, not shown (first: {reason})")


class DisplayCollector:
    """Gathers the display topics of one read: :meth:`tap` a source, read it, then :meth:`store` into the session."""

    def __init__(self, reading: DisplayReading | None = None) -> None:
        self.reading = reading or DisplayReading()
        self._topics: dict[str, _TopicCollector | None] = {}  # None: not a display topic read

    def tap(self, source: MessageSource) -> MessageSource:
        """``source`` with its display messages collected as they are read (all messages go on unchanged)."""
        return _DisplayTap(source, self)

    def collector(self, source: MessageSource, topic: str) -> _TopicCollector | None:
        if topic not in self._topics:
            info = source.topics[topic]
            wanted = self.reading.wants(topic, info.msgtype)
            limits = self.reading.topic_limits.get(topic, self.reading.limits)
            self._topics[topic] = (_TopicCollector(topic, info.msgtype, int(info.expected), limits,
                                                   self.reading.first_only) if wanted else None)
        return self._topics[topic]

    def displays(self) -> dict[str, DisplayMessages]:
        """Topic -> its kept messages, by topic name."""
        return {name: c.result() for name, c in sorted(self._topics.items()) if c is not None}

    def problems(self) -> list[str]:
        return [line for _, c in sorted(self._topics.items()) if c is not None for line in c.problems()]

    def store(self, session: Any) -> None:
        """Put the collected topics into ``session.displays`` and their problems into ``session.problems``."""
        session.displays = self.displays()
        session.problems.extend(p for p in self.problems() if p not in session.problems)


class _DisplayTap:
    """A message source whose display messages also go to a :class:`DisplayCollector`."""

    def __init__(self, source: MessageSource, collector: DisplayCollector) -> None:
        self._source = source
        self._collector = collector

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)

    def message_runs(self, topics: Collection[str] | None = None, run_types: Collection[str] = ()
                     ) -> Iterator[SourceItem]:
        source, reading = self._source, self._collector.reading
        if topics is not None:  # the display topics' bytes are wanted too
            topics = set(topics) | {name for name, t in source.topics.items() if reading.wants(name, t.msgtype)}
        collector_of = self._collector.collector
        for item in source.message_runs(topics, run_types):
            collector = collector_of(source, item[0])
            if collector is not None:
                for _, log_ns, data in (item.messages() if isinstance(item, MessageRun) else (item,)):
                    collector.add(log_ns, data)
            yield item


def describe(messages: DisplayMessages) -> str:
    """The size of a topic's first message in words ("30000 points", "200 x 100 cells of 0.05 m"), "" when it has
    none."""
    if not len(messages.messages):
        return ""
    m = messages.messages[0]
    if hasattr(m, "resolution"):
        return f"{m.width} x {m.height} cells of {m.resolution:g} m"
    if hasattr(m, "pixels"):
        return f"{m.pixels.shape[1]} x {m.pixels.shape[0]} pixels ({m.encoding})"
    if hasattr(m, "format"):
        return f"{len(m.data)} bytes of {m.format or 'compressed image'}"
    if hasattr(m, "distortion_model"):
        return f"{m.width} x {m.height} pixel camera"
    if hasattr(m, "trajectories"):
        return f"{sum(len(t.joint.times_from_start_ns) for t in m.trajectories)} waypoints"
    if hasattr(m, "times_from_start_ns"):
        return f"{len(m.times_from_start_ns)} waypoints"
    if getattr(m, "echoes", None) is not None:
        return f"{len(m.points)} returns of {m.num_rays} rays, up to {int(m.echoes.max(initial=0))} echoes each"
    for name, unit in (("points", "points"), ("positions", "poses")):
        if hasattr(m, name):
            return f"{len(getattr(m, name))} {unit}"
    return "1 pose"
