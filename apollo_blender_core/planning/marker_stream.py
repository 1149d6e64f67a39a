"""Reading a session for replay with its markers streamed into a marker planner (pure: no ROS, no bpy).

:func:`read_session` keeps every marker message (as columns, :class:`Marker` objects made when they are used):
a 10-minute session with a 30 Hz MarkerArray of 100 line strips holds gigabytes of them. Replay needs only what
the markers become on the replay frames, so :func:`read_session_for_replay` reads the same session through the same
reader (:mod:`apollo_blender_core.session.reader`, JointState and TF in runs) but hands the marker messages, a few
dozen of a topic at a time, decoded by the same fast decoder (:mod:`apollo_blender_core.session.decode.markers_cdr`;
a run of one layout in one vectorised pass) into columns, to a
:class:`~apollo_blender_core.planning.markers.MarkerTimelineBuilder` and drops them. Everything else in the returned
:class:`Session` is as ``read_session`` makes it, except ``markers``, which stays empty.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterator
from typing import Any

from apollo_blender_core.planning.markers import DEFAULT_MAX_POINTS, MarkerTimelineBuilder
from apollo_blender_core.session.decode.marker_events import MARKER_ARRAY_TYPE, MARKER_TYPE
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder, PendingMarkers
from apollo_blender_core.session.display_reading import DisplayReading
from apollo_blender_core.session.reader import Session, collect_session, open_session_source
from apollo_blender_core.session.sources.records import BagSource, MessageRun, SourceItem


def read_session_for_replay(
    path: str | os.PathLike[str], *, progress: bool = False, max_points: int = DEFAULT_MAX_POINTS,
    displays: DisplayReading | None = None,
) -> tuple[Session, MarkerTimelineBuilder]:
    """Read a session or bag as :func:`read_session` does, with markers streamed into a planner (and the display
    topics of ``displays`` in ``session.displays``).

    Returns:
        ``(session, builder)``: ``session.markers`` is empty and ``builder`` (pass it to
        ``replay.plan_replay(..., markers=builder)``) holds them. A marker topic that goes back in time is put in
        order by the planner.

    Raises:
        SessionError: as :func:`read_session`.
    """
    builder = MarkerTimelineBuilder(max_points=max_points)
    streaming = _MarkerStreamingSource(open_session_source(path), builder)
    session = collect_session(streaming, progress=progress, displays=displays)
    streaming.restore_times(session)
    return session, builder


class _MarkerStreamingSource:
    """A :class:`BagSource` whose marker messages go to a planner instead of the reader's message stream (runs of
    other kinds pass through as they are)."""

    def __init__(self, source: BagSource, builder: MarkerTimelineBuilder) -> None:
        self._source = source
        self._builder = builder
        self._decoders: dict[str, MarkerDecoder | None] = {}  # None: not a marker topic
        self._waiting: dict[str, PendingMarkers] = {}  # topic -> messages not decoded yet
        self.first: dict[str, int] = {}
        self.last: dict[str, int] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)

    def message_runs(self, topics: Collection[str] | None = None, run_types: Collection[str] = ()
                     ) -> Iterator[SourceItem]:
        decoders = self._decoders
        for item in self._source.message_runs(topics, run_types):
            topic = item[0]
            decoder = decoders[topic] if topic in decoders else self._decoder(topic)
            if decoder is None:
                yield item
            elif isinstance(item, MessageRun):  # not asked for, but a source may group any kind
                for _, log_ns, data in item.messages():
                    self._feed(decoder, log_ns, data)
            else:
                self._feed(decoder, item[1], item[2])
        for decoder in decoders.values():
            if decoder is not None:
                self._flush(decoder)

    def _decoder(self, topic: str) -> MarkerDecoder | None:
        info = self._source.topics[topic]
        decoder = None
        if info.msgtype in (MARKER_TYPE, MARKER_ARRAY_TYPE):
            decoder = MarkerDecoder.for_topic(topic, info.msgtype, info.msgdef, typestore=self._typestore,
                                              problems=self._source.problems)
        self._decoders[topic] = decoder
        return decoder

    def _typestore(self) -> Any:
        try:
            return self._source.typestore
        except Exception as exc:  # the reader notes this too when it needs the typestore
            note = f"the bag's message definitions cannot all be loaded ({exc}); standard definitions used"
            if note not in self._source.problems:
                self._source.problems.append(note)
            return None

    def _feed(self, decoder: MarkerDecoder, log_ns: int, data: bytes) -> None:
        topic = decoder.topic
        if topic not in self.first or log_ns < self.first[topic]:
            self.first[topic] = log_ns
        if log_ns > self.last.get(topic, log_ns - 1):
            self.last[topic] = log_ns
        waiting = self._waiting.get(topic)
        if waiting is None:
            waiting = self._waiting[topic] = PendingMarkers(topic)
        if waiting.add(data, log_ns):
            self._flush(decoder)

    def _flush(self, decoder: MarkerDecoder) -> None:
        """Decode the messages waiting on ``decoder``'s topic (together: a run of one layout is one vectorised
        pass) into the planner."""
        waiting = self._waiting.pop(decoder.topic, None)
        if waiting is None:
            return
        for logs, block in decoder.decode_rows(waiting.datas, waiting.log_ns):
            self._builder.add_rows(decoder.topic, logs, block)

    def restore_times(self, session: Session) -> None:
        """Put the marker topics' first/last log times (the reader did not see them) into ``session``."""
        if not self.first:
            return
        seen_other = any(info.first_ns or info.last_ns for name, info in session.topics.items()
                         if name not in self.first)
        for name, first in self.first.items():
            info = session.topics.get(name)
            if info is not None:
                info.first_ns, info.last_ns = first, self.last[name]
        start, end = min(self.first.values()), max(self.last.values())
        session.start_ns = min(session.start_ns, start) if seen_other else start
        session.end_ns = max(session.end_ns, end) if seen_other else end
