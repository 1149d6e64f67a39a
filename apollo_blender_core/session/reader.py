"""``read_session``: a session file or any rosbag -> :class:`Session` of numpy arrays (pure: no ROS, no bpy).

What is decoded, by message type (any topic name):

- ``sensor_msgs/msg/JointState`` -> :attr:`Session.joint_states`, one trajectory merged by joint name;
- ``tf2_msgs/msg/TFMessage`` (and ROS 1 ``tf/tfMessage``) -> :attr:`Session.tf`; topics named ``.../tf_static``
  are static;
- ``visualization_msgs/msg/Marker`` / ``MarkerArray`` -> :attr:`Session.markers`;
- ``std_msgs/msg/String`` on a topic named ``.../robot_description`` -> :attr:`Session.robot_descriptions`.

Every other topic is only counted. All times are log times in int nanoseconds (the bag's timeline).

Session format versions (the metadata record's ``version``): see :mod:`apollo_blender_core.session.format`.
A session written by a newer apollo_blender is refused with a message saying to upgrade.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import SessionError
from apollo_blender_core.progress import Progress
from apollo_blender_core.session.decode.jointstate import (
    JOINT_STATE_TYPE,
    JointStateBatch,
    JointTrajectory,
    decode_joint_state_rows,
    decode_joint_states,
    merge_joint_states,
)
from apollo_blender_core.session.decode.marker_events import (
    MARKER_ARRAY_TYPE,
    MARKER_TYPE,
    MarkerBlock,
    MarkerEvent,
    MarkerEvents,
    paused_gc,
)
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder, PendingMarkers
from apollo_blender_core.session.decode.string_msg import decode_string_cdr, is_description_topic, robot_name_of
from apollo_blender_core.session.decode.tf import TF_TYPES, TFBuffer, TFSamples, decode_tf_messages
from apollo_blender_core.session.display_reading import DisplayCollector, DisplayMessages, DisplayReading
from apollo_blender_core.session.format import (
    METADATA_NAME,
    SESSION_FORMAT,
    SESSION_VERSION,
    SessionMetadata,
    decode_metadata,
)
from apollo_blender_core.session.sources.bags import open_bag
from apollo_blender_core.session.sources.records import BagSource, MessageRun, MessageSource

if TYPE_CHECKING:
    from collections.abc import MutableSequence

    from rosbags.typesys.store import Typestore

# Raw JointState/TF messages are decoded in batches of this many, so memory stays bounded on long bags.
_BATCH = 200_000


@dataclass
class TopicInfo:
    """One topic: ``type``, message ``count``, first/last log time (0 when empty), ``qos`` YAML ("" unknown)."""

    name: str
    type: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    qos: str = ""

    @property
    def rate_hz(self) -> float:
        """Mean message rate over the topic's own time span (0 for fewer than two messages)."""
        if self.count < 2 or self.last_ns <= self.first_ns:
            return 0.0
        return (self.count - 1) * 1e9 / (self.last_ns - self.first_ns)


@dataclass
class Session:
    """Everything read from a session or bag. Times are log times, int nanoseconds."""

    path: Path
    kind: str  # "session", "mcap", "rosbag2" or "rosbag1"
    robot_descriptions: list[tuple[int, str]] = field(default_factory=list)
    assets: dict[str, bytes] = field(default_factory=dict)
    joint_states: JointTrajectory = field(default_factory=JointTrajectory.empty)
    #: every marker as it arrived, in log-time order (list-like; the :class:`MarkerEvent` objects are made on
    #: first use, so reading a marker-heavy bag costs columns only)
    markers: MutableSequence[MarkerEvent] = field(default_factory=MarkerEvents)
    tf: TFBuffer = field(default_factory=TFBuffer)
    start_ns: int = 0
    end_ns: int = 0
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    metadata: SessionMetadata = field(default_factory=lambda: SessionMetadata())
    #: median of (log time - header stamp) over stamped JointState and dynamic TF messages: add it to a header
    #: stamp (e.g. ``Marker.stamp_ns``) to place it on the log-time axis; 0 when nothing is stamped. Large for
    #: bags recorded with simulated time.
    header_to_log_ns: int = 0
    #: display topics (point clouds, scans, maps, ...) decoded when the read asked for them, by topic
    displays: dict[str, DisplayMessages] = field(default_factory=dict)

    @property
    def robot_description(self) -> str | None:
        """The latest URDF text, None when the bag has none."""
        return self.robot_descriptions[-1][1] if self.robot_descriptions else None

    @property
    def robot_name(self) -> str | None:
        """The robot's name from the metadata or the URDF's ``<robot name=...>``."""
        name = self.metadata.get("robot_name") or self.metadata.get("info", {}).get("robot_name")
        if isinstance(name, str) and name:
            return name
        return robot_name_of(self.robot_description or "")

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    @property
    def is_session(self) -> bool:
        """Whether this is an apollo_blender session (not a plain bag)."""
        return self.kind == "session"


def check_session_version(record: dict[str, str], path: Path) -> None:
    """Raise SessionError when a session metadata record is from a newer format version than this code reads."""
    if record.get("format") not in (None, SESSION_FORMAT):
        return
    try:
        version = int(record.get("version", "1"))
    except ValueError:
        raise SessionError(
            f"{path}: the session metadata has a non-integer version {record.get('version')!r}; the file is damaged"
        ) from None
    if version > SESSION_VERSION:
        raise SessionError(
            f"{path} is a session of format version {version}, written by {record.get('library', 'a newer tool')}; "
            f"this apollo_blender reads versions up to {SESSION_VERSION}. Upgrade apollo_blender "
            "(pip install -U apollo_blender) to read it"
        )


def read_session(path: str | os.PathLike[str], *, progress: bool = False,
                 displays: DisplayReading | None = None) -> Session:
    """Read a session file or any rosbag into a :class:`Session`.

    Args:
        path: a session / bare ``.mcap`` file, a ROS 2 bag folder (sqlite3 or mcap, split or not, with or without
            ``metadata.yaml``), a ``.db3`` file or a ROS 1 ``.bag`` (plain, bz2, lz4).
        progress: show the progress over the messages on stderr (:class:`~apollo_blender_core.progress.Progress`).
        displays: also decode these display topics into :attr:`Session.displays` (None: none).

    Raises:
        SessionError: the path is not a readable bag, is broken, or is a session from a newer version.
    """
    return collect_session(open_session_source(path), progress=progress, displays=displays)


def open_session_source(path: str | os.PathLike[str]) -> BagSource:
    """Open ``path`` as a message source for :func:`collect_session`, refusing sessions from a newer version."""
    path = Path(path)
    source = open_bag(path)
    source.on_metadata = lambda name, record: check_session_version(record, path) if name == METADATA_NAME else None
    if METADATA_NAME in source.metadata:
        check_session_version(source.metadata[METADATA_NAME], path)
    return source


def collect_session(source: MessageSource, *, progress: bool = False,
                    displays: DisplayReading | None = None) -> Session:
    """Read every message of ``source`` once into a :class:`Session` (a wrapping source may divert some), with
    the display topics of ``displays`` in :attr:`Session.displays`."""
    collector = None if displays is None else DisplayCollector(displays)
    with paused_gc():  # many small objects, none in a cycle
        session = _collect(source if collector is None else collector.tap(source), progress=progress)
    if collector is not None:
        collector.store(session)
    return session


class _Collector:
    """Gathers raw messages by kind while the bag is read once; decodes in batches."""

    def __init__(self, source: MessageSource) -> None:
        self.source = source
        self.joint_raw: dict[str, tuple[list[bytes], list[int]]] = {}
        self.joint_batches: dict[str, list[JointStateBatch]] = {}
        self.tf_raw: dict[str, tuple[list[bytes], list[int]]] = {}
        self.tf_samples: dict[bool, list[TFSamples]] = {True: [], False: []}
        self.marker_blocks: list[tuple[int, str, MarkerBlock]] = []
        self.marker_decoders: dict[str, MarkerDecoder] = {}
        # marker messages of one topic not decoded yet (decoded together; another topic's first: in arrival order)
        self.marker_raw = PendingMarkers()
        self.descriptions: list[tuple[int, str]] = []
        self.first: dict[str, int] = {}
        self.last: dict[str, int] = {}

    def kind_of(self, topic: str) -> str | None:
        msgtype = self.source.topics[topic].msgtype
        if msgtype == JOINT_STATE_TYPE:
            return "joint"
        if msgtype in TF_TYPES:
            return "tf"
        if msgtype in (MARKER_TYPE, MARKER_ARRAY_TYPE):
            return "marker"
        if is_description_topic(topic, msgtype):
            return "description"
        return None

    def add(self, topic: str, log_ns: int, data: bytes, kind: str) -> None:
        if kind in ("joint", "tf"):  # raw bytes, decoded in batches of _BATCH messages
            raw, flush = (self.joint_raw, self.flush_joint) if kind == "joint" else (self.tf_raw, self.flush_tf)
            datas, logs = raw.setdefault(topic, ([], []))
            datas.append(data)
            logs.append(log_ns)
            if len(datas) >= _BATCH:
                flush(topic)
        elif kind == "marker":
            if self.marker_raw.topic != topic:
                self.flush_markers()
                self.marker_raw = PendingMarkers(topic)
            if self.marker_raw.add(data, log_ns):
                self.flush_markers()
        elif kind == "description":
            text = _decode_string(data)
            if text is None:
                self.source.problems.append(f"a robot_description message on {topic} at {log_ns} ns is not a String")
            else:
                self.descriptions.append((log_ns, text))

    def typestore(self) -> Typestore | None:
        from rosbags.typesys import TypesysError

        try:
            return self.source.typestore
        except TypesysError as exc:  # a bag whose own definitions rosbags cannot register: decoders use defaults
            note = f"the bag's message definitions cannot all be loaded ({exc}); standard definitions used"
            if note not in self.source.problems:
                self.source.problems.append(note)
            return None

    def add_run(self, run: MessageRun, kind: str | None) -> None:
        """A run of JointState or TF messages (the kinds asked for in runs)."""
        topic, log_ns = run.topic, run.log_ns
        low, high = int(log_ns.min()), int(log_ns.max())
        self.first[topic] = min(self.first.get(topic, low), low)
        self.last[topic] = max(self.last.get(topic, high), high)
        if kind == "joint":
            batches = decode_joint_state_rows(run.rows, log_ns, typestore=self.typestore,
                                              problems=self.source.problems, topic=topic)
            self.joint_batches.setdefault(topic, []).extend(batches)
        elif kind == "tf":  # TF batches keep message order: the run joins the raw messages
            datas, logs = self.tf_raw.setdefault(topic, ([], []))
            datas.extend(map(bytes, run.rows))
            logs.extend(log_ns.tolist())
            if len(datas) >= _BATCH:
                self.flush_tf(topic)

    def flush_markers(self) -> None:
        pending = self.marker_raw
        topic, datas, logs = pending.topic, pending.datas, pending.log_ns
        self.marker_raw = PendingMarkers(topic)
        if not datas:
            return
        decoder = self.marker_decoders.get(topic)
        if decoder is None:
            info = self.source.topics[topic]
            decoder = self.marker_decoders[topic] = MarkerDecoder.for_topic(
                topic, info.msgtype, info.msgdef, typestore=self.typestore, problems=self.source.problems)
        self.marker_blocks.extend((log, topic, block) for log, block in decoder.decode(datas, logs))

    def flush_joint(self, topic: str) -> None:
        datas, logs = self.joint_raw.pop(topic, ([], []))
        if datas:
            batches = decode_joint_states(
                datas, np.array(logs, np.int64), typestore=self.typestore, problems=self.source.problems, topic=topic
            )
            self.joint_batches.setdefault(topic, []).extend(batches)

    def flush_tf(self, topic: str) -> None:
        datas, logs = self.tf_raw.pop(topic, ([], []))
        if datas:
            msgtype = self.source.topics[topic].msgtype
            samples = decode_tf_messages(
                datas, logs, typestore=self.typestore, msgtype=msgtype, problems=self.source.problems, topic=topic
            )
            self.tf_samples[topic.rstrip("/").endswith("tf_static")].append(samples)


def _decode_string(data: bytes) -> str | None:
    """The text of a ``std_msgs/String`` message; None when it is empty or not one."""
    try:
        return decode_string_cdr(data) or None
    except ValueError:
        return None


def _clock_offset(log_times: list[NDArray[np.int64]], header_stamps: list[NDArray[np.int64]]) -> int:
    """Median (log - header) over the samples whose header stamp is set."""
    logs = np.concatenate(log_times) if log_times else np.zeros(0, np.int64)
    headers = np.concatenate(header_stamps) if header_stamps else np.zeros(0, np.int64)
    stamped = headers > 0
    if not stamped.any():
        return 0
    return int(np.median(logs[stamped] - headers[stamped]))


def _concat_samples(parts: list[TFSamples]) -> TFSamples:
    if not parts:
        return TFSamples()
    return TFSamples(
        np.concatenate([p.log_ns for p in parts]),
        np.concatenate([p.header_ns for p in parts]),
        [f for p in parts for f in p.parent],
        [f for p in parts for f in p.child],
        np.concatenate([p.translation for p in parts]),
        np.concatenate([p.rotation for p in parts]),
    )


def _collect(source: MessageSource, *, progress: bool) -> Session:
    collector = _Collector(source)
    kinds: dict[str, str | None] = {}
    first, last = collector.first, collector.last
    # Only the kinds we decode need their bytes (ROS 1 messages are converted to CDR one by one).
    wanted = {t for t in source.topics if collector.kind_of(t) is not None} if source.kind == "rosbag1" else None
    # JointState and TF messages may come in runs: decoded without a Python step per message
    messages = source.message_runs(wanted, run_types=(JOINT_STATE_TYPE, *TF_TYPES))
    bar = Progress(source.expected_messages or None, unit="msg", desc=source.path.name) if progress else None
    try:
        for item in messages:
            if isinstance(item, MessageRun):
                collector.add_run(item, collector.kind_of(item.topic))  # a few per chunk at most
                if bar is not None:
                    bar.update(len(item.log_ns))
                continue
            topic, log_ns, data = item
            kind = kinds.get(topic, "?")
            if kind == "?":
                kind = kinds[topic] = collector.kind_of(topic)
            if topic not in first:
                first[topic] = log_ns
                last[topic] = log_ns
            elif log_ns < first[topic]:
                first[topic] = log_ns
            elif log_ns > last[topic]:
                last[topic] = log_ns
            if kind is not None:
                collector.add(topic, log_ns, data, kind)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    for topic in list(collector.joint_raw):
        collector.flush_joint(topic)
    for topic in list(collector.tf_raw):
        collector.flush_tf(topic)
    collector.flush_markers()

    session = Session(path=source.path, kind=source.kind, problems=source.problems, assets=source.attachments)
    session.topics = {
        name: TopicInfo(name, t.msgtype, t.count, first.get(name, 0), last.get(name, 0), t.qos)
        for name, t in sorted(source.topics.items())
    }
    if first:
        session.start_ns = min(first.values())
        session.end_ns = max(last.values())
    record = source.metadata.get(METADATA_NAME)
    if record is not None:
        session.metadata = decode_metadata(record)
    session.joint_states = merge_joint_states(sorted(collector.joint_batches.items()))
    dynamic_tf = _concat_samples(collector.tf_samples[False])
    session.tf = TFBuffer(dynamic_tf, _concat_samples(collector.tf_samples[True]))
    traj = session.joint_states
    session.header_to_log_ns = _clock_offset(
        [traj.stamps_ns, dynamic_tf.log_ns], [traj.header_stamps_ns, dynamic_tf.header_ns]
    )
    session.problems.extend(session.tf.problems)
    collector.marker_blocks.sort(key=lambda entry: entry[0])  # stable: arrival order kept at equal log times
    session.markers = MarkerEvents.from_blocks(collector.marker_blocks)
    history: list[tuple[int, str]] = []
    for stamp, text in sorted(collector.descriptions, key=lambda item: item[0]):
        if not history or history[-1][1] != text:  # a latched description re-sent unchanged is not a new one
            history.append((stamp, text))
    session.robot_descriptions = history
    return session
