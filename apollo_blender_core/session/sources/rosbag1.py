"""ROS 1 bags (plain, bz2, lz4) as a :class:`~apollo_blender_core.session.sources.records.BagSource` of ROS 2 CDR
messages.

Read with rosbags' rosbag1 reader and the noetic typestore as the base: old bags embed a ``roslib/Header``
definition that AnyReader refuses. Messages are deserialised as ROS 1 and serialised again as ROS 2 CDR through
message objects (rosbags 0.11.9's ``ros1_to_cdr`` misreads string arrays); ``std_msgs/Header`` loses ``seq`` on
the way, and the legacy ``tf/tfMessage`` becomes ``tf2_msgs/msg/TFMessage`` (identical layout).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session.decode.typestores import build_typestore, decode_errors, ros2_store
from apollo_blender_core.session.format import qos_profiles_yaml
from apollo_blender_core.session.sources.records import (
    DEFAULT_ROS2_DISTRO,
    RENAMED_TYPES,
    BagSource,
    BagTopic,
    SourceItem,
    messages_until_damage,
    normalize_topic,
)

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.rosbag1 import Reader
    from rosbags.typesys.store import Typestore

# What rosbags' rosbag1 reader raises on damaged bytes (besides its ReaderError): bz2/lz4 decompression errors,
# short reads, undecodable strings.
_DAMAGE: tuple[type[Exception], ...] = (struct.error, UnicodeDecodeError, RuntimeError, OSError, EOFError,
                                        AssertionError, IndexError, KeyError, ValueError)

# a latched ROS 1 topic, as the ROS 2 QoS that replays it the same way
_LATCHED = {"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "transient_local"}


# -- ROS 1 --------------------------------------------------------------------------------------------------------


def open_rosbag1(path: Path, files: list[Path] | None = None) -> BagSource:
    """Open a ROS 1 bag, or several (``files``, e.g. the parts of ``rosbag record --split``) as one recording
    whose messages are merged in time order."""
    import heapq

    from rosbags.rosbag1 import Reader
    from rosbags.rosbag1.reader import ReaderError
    from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

    damage: tuple[type[Exception], ...] = (ReaderError, *_DAMAGE)
    readers: list[Reader] = []
    try:
        for file in files or [path]:
            reader = Reader(file)
            reader.open()
            readers.append(reader)
    except damage as exc:
        for reader in readers:
            reader.close()
        reason = str(exc) if isinstance(exc, ReaderError) else f"{type(exc).__name__}: {exc}"
        raise SessionError(f"cannot read ROS 1 bag {file}: {reason}; the file is damaged or not a bag") from None
    connections = [conn for reader in readers for conn in reader.connections]
    noetic = get_typestore(Stores.ROS1_NOETIC)
    own: dict[str, Any] = {}
    source = BagSource(path=path, kind="rosbag1", topics={}, distro="noetic")
    try:
        for conn in connections:
            msgtype = conn.msgtype
            if msgtype in noetic.fielddefs or msgtype in own:
                continue  # standard types: noetic's definitions (old bags embed ones AnyReader refuses)
            if not conn.msgdef.data.strip():
                raise SessionError(
                    f"ROS 1 bag {path} is broken: topic {conn.topic!r} ({msgtype}) has an empty message definition "
                    f"(md5 {conn.digest}), so its messages cannot be decoded; re-record the bag or rewrite it with "
                    "a tool that knows the type"
                )
            try:
                parsed = get_types_from_msg(conn.msgdef.data, msgtype)
            except TypesysError as exc:
                raise SessionError(
                    f"ROS 1 bag {path}: the definition of {msgtype} on {conn.topic!r} cannot be parsed ({exc})"
                ) from None
            own.update({name: tree for name, tree in parsed.items() if name not in noetic.fielddefs})
        used = {conn.msgtype for conn in connections}
        ros1_store = build_typestore(noetic, {}, extra=own, roots=used)
        # The same types as ROS 2 sees them: only std_msgs/Header differs (no seq) among those we decode.
        ros2_header = ros2_store(DEFAULT_ROS2_DISTRO).fielddefs["std_msgs/msg/Header"]
        as_ros2 = build_typestore(noetic, {}, extra={**own, "std_msgs/msg/Header": ros2_header}, roots=used)
        source._typestore = as_ros2
        for conn in connections:
            topic = normalize_topic(conn.topic)
            msgtype = RENAMED_TYPES.get(conn.msgtype, conn.msgtype)
            if topic not in source.topics:
                if conn.topic != topic and f"ROS 1 topic {conn.topic!r} read as {topic!r}" not in source.problems:
                    source.problems.append(f"ROS 1 topic {conn.topic!r} read as {topic!r}")
                msgdef = as_ros2.generate_msgdef(conn.msgtype, ros_version=2)[0]
                qos = qos_profiles_yaml(_LATCHED) if _latched(conn) else ""
                source.topics[topic] = BagTopic(topic, msgtype, msgdef, qos)
            elif source.topics[topic].msgtype != msgtype:
                source.problems.append(
                    f"topic {topic!r} carries both {source.topics[topic].msgtype!r} and {msgtype!r}: only the first "
                    "is read"
                )
    except BaseException:
        for reader in readers:
            reader.close()
        raise

    def iterate(wanted: Collection[str] | None, run_types: Collection[str]) -> Iterator[SourceItem]:
        # rosbags 0.11.9's ros1_to_cdr misreads string arrays, so go through message objects.
        converters: dict[str, Callable[[object], object]] = {}
        failed: dict[str, int] = {}
        streams = [reader.messages() for reader in readers]
        try:
            for conn, stamp, data in messages_until_damage(
                streams[0] if len(streams) == 1 else heapq.merge(*streams, key=_stamp), path, source.problems,
                damage,
            ):
                topic = normalize_topic(conn.topic)
                if source.topics[topic].msgtype != RENAMED_TYPES.get(conn.msgtype, conn.msgtype):
                    continue
                if wanted is not None and topic not in wanted:
                    source.topics[topic].count += 1
                    yield topic, int(stamp), b""
                    continue
                try:
                    msg = ros1_store.deserialize_ros1(data, conn.msgtype)
                    convert = converters.get(conn.msgtype)
                    if convert is None:
                        convert = converters[conn.msgtype] = _object_converter(as_ros2, conn.msgtype)
                    cdr = as_ros2.serialize_cdr(convert(msg), conn.msgtype)
                except decode_errors() as exc:
                    failed[topic] = failed.get(topic, 0) + 1
                    if failed[topic] == 1:
                        source.problems.append(
                            f"{conn.msgtype} messages on {topic!r} cannot be decoded ({type(exc).__name__}: {exc}); "
                            "they are skipped"
                        )
                    continue
                source.topics[topic].count += 1
                yield topic, int(stamp), bytes(cdr)
        finally:
            for reader in readers:
                reader.close()
            for topic, n in failed.items():
                source.problems.append(f"{n} message(s) on {topic!r} skipped: they cannot be decoded")

    source._iterate = iterate
    source.expected_messages = sum(c.msgcount for c in connections)
    for conn in (c for c in connections if normalize_topic(c.topic) in source.topics):
        source.topics[normalize_topic(conn.topic)].expected += conn.msgcount
    return source


def _stamp(item: tuple[Connection, int, bytes]) -> int:
    return item[1]


def _object_converter(store: Typestore, msgtype: str) -> Callable[[object], object]:
    """A function turning a message object of another store into ``store``'s class for ``msgtype`` (by field
    name; fields the target lacks, such as ROS 1's ``Header.seq``, are dropped)."""
    from rosbags.interfaces import Nodetype

    cls = store.types[msgtype]
    # field name, converter of a nested message or None, is a sequence
    plan: list[tuple[str, Callable[[object], object] | None, bool]] = []
    fields: list[tuple[str, tuple[Any, Any]]] = list(store.fielddefs[msgtype][1])
    for name, (nodetype, desc) in fields:
        if nodetype == Nodetype.NAME:
            plan.append((name, _object_converter(store, desc), False))
        elif nodetype in (Nodetype.ARRAY, Nodetype.SEQUENCE) and desc[0][0] == Nodetype.NAME:
            plan.append((name, _object_converter(store, desc[0][1]), True))
        else:
            plan.append((name, None, False))

    def convert(obj: object) -> object:
        kwargs: dict[str, Any] = {}
        for name, sub, many in plan:
            value = getattr(obj, name)
            if sub is not None:
                value = [sub(v) for v in value] if many else sub(value)
            kwargs[name] = value
        return cls(**kwargs)

    return convert


def _latched(conn: Connection) -> bool:
    return bool(getattr(conn.ext, "latching", 0))
