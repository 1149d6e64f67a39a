"""What every bag source shares: the opened bag (:class:`BagSource`), its topics, the items its message stream
yields and the shapes of the connection objects the readers hand over. No reader lives here, so each reader
(:mod:`.bags`, :mod:`.rosbag1`) depends on this module and none on another.

A message stream yields :data:`RawMessage` tuples ``(topic, log_time_ns, cdr_bytes)``; a caller that asks for
runs (:meth:`BagSource.message_runs`) also gets :class:`MessageRun` items: many messages of one topic and one
byte length at once, as numpy columns, where the file stores them back to back.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import SessionError

if TYPE_CHECKING:
    from tempfile import TemporaryDirectory

    from rosbags.typesys.store import Typestore

#: ROS 1 type names that mean the same as a ROS 2 one and are renamed on reading.
RENAMED_TYPES = {"tf/msg/tfMessage": "tf2_msgs/msg/TFMessage"}
#: Typestore used for ROS 2 bags without embedded definitions when metadata.yaml names no known distro.
DEFAULT_ROS2_DISTRO = "humble"

ConnectionT = TypeVar("ConnectionT")  # a rosbags reader's connection type

#: one message: topic, log time (ns), CDR bytes (``b""`` for a topic whose bytes were not asked for)
RawMessage = tuple[str, int, bytes]


class MessageRun(NamedTuple):
    """``k`` consecutive messages of one topic, all ``L`` bytes long: ``log_ns`` (k,) int64, ``rows`` (k, L) uint8
    (one message per row)."""

    topic: str
    log_ns: NDArray[np.int64]
    rows: NDArray[np.uint8]

    def messages(self) -> Iterator[RawMessage]:
        """The run as single messages."""
        for log_ns, row in zip(self.log_ns.tolist(), self.rows, strict=True):
            yield self.topic, log_ns, row.tobytes()


SourceItem = RawMessage | MessageRun
#: a source's reading function: ``(topics whose bytes are wanted or None, message types that may come in runs)``
Iterate = Callable[[Collection[str] | None, Collection[str]], Iterator[SourceItem]]


@dataclass
class BagTopic:
    """One topic of a bag. ``msgdef`` is the ros2msg text ("" when the bag has none), ``qos`` rosbag2's
    ``offered_qos_profiles`` YAML ("" when unknown)."""

    name: str
    msgtype: str
    msgdef: str = ""
    qos: str = ""
    count: int = 0
    expected: int = 0  # messages the file's summary announces (0 when it has none)


class MessageSource(Protocol):
    """What :func:`~apollo_blender_core.session.reader.collect_session` reads: a :class:`BagSource` or a wrapper
    diverting some of its messages."""

    path: Path
    kind: str
    topics: dict[str, BagTopic]
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    problems: list[str]
    expected_messages: int

    @property
    def typestore(self) -> Typestore: ...

    def message_runs(
        self, topics: Collection[str] | None = None, run_types: Collection[str] = ()
    ) -> Iterator[SourceItem]: ...


@dataclass
class BagSource:
    """An opened bag. Its messages may be read once (:meth:`messages` or :meth:`message_runs`)."""

    path: Path
    kind: str  # "session", "mcap", "rosbag2" or "rosbag1"
    topics: dict[str, BagTopic]
    attachments: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    distro: str = DEFAULT_ROS2_DISTRO
    #: messages the summaries announce for readable topics (0 when unknown): for progress bars
    expected_messages: int = 0
    #: called with (name, record) for every MCAP metadata record, as soon as it is read
    on_metadata: Callable[[str, dict[str, str]], None] | None = None
    _iterate: Iterate | None = None
    _typestore: Typestore | None = None
    _definitions: dict[str, tuple[str, str]] = field(default_factory=dict)  # msgtype -> (format, text)
    _keep: list[TemporaryDirectory[str]] = field(default_factory=list)  # folders living as long as the source
    _base_store: Typestore | None = None

    def messages(self, topics: Collection[str] | None = None) -> Iterator[RawMessage]:
        """``(topic, log_time_ns, cdr_bytes)`` in file order (log-time order within each file of a bag).

        Args:
            topics: decode (convert, copy) only these topics: the others are yielded with empty data (``b""``),
                so their counts and times stay known at no cost; None for all. Topics of a file without summary
                are added to :attr:`topics` as they are met.
        """
        for item in self.message_runs(topics):
            if isinstance(item, MessageRun):
                yield from item.messages()
            else:
                yield item

    def message_runs(
        self, topics: Collection[str] | None = None, run_types: Collection[str] = ()
    ) -> Iterator[SourceItem]:
        """As :meth:`messages`, but messages of the types in ``run_types`` may come as :class:`MessageRun` items
        where the file stores many of one topic and length back to back (no Python object per message)."""
        if self._iterate is None:
            raise SessionError(f"the messages of {self.path} were already read; open the bag again")
        iterate, self._iterate = self._iterate, None
        return iterate(None if topics is None else set(topics), run_types)

    @property
    def typestore(self) -> Typestore:
        """A typestore knowing every type of this bag: the distro's standard types, overridden by the bag's own
        definitions (built on first use)."""
        if self._typestore is None:
            from apollo_blender_core.session.decode.typestores import build_typestore, ros2_store

            self._typestore = build_typestore(self._base_store or ros2_store(self.distro), self._definitions)
        return self._typestore


def normalize_topic(name: str) -> str:
    """Topic names with a leading slash (ROS 1 bags often store ``joint_states``)."""
    return name if name.startswith("/") else "/" + name


def messages_until_damage(
    stream: Iterator[tuple[ConnectionT, int, bytes]],
    file: Path,
    problems: list[str],
    errors: tuple[type[BaseException], ...],
) -> Iterator[tuple[ConnectionT, int, bytes]]:
    """The ``(connection, stamp_ns, data)`` items of a rosbags reader's ``messages()`` up to the first damaged part.

    Readers raise ``errors`` there (e.g. sqlite3.DatabaseError for a malformed database; RuntimeError from lz4/bz2,
    AssertionError, struct.error or ReaderError for a ROS 1 chunk); one line naming ``file`` and how many messages
    came before goes to ``problems`` and the stream ends, so what was readable is kept.
    """
    count = 0
    while True:
        try:
            item = next(stream)
        except StopIteration:
            return
        except errors as exc:
            problems.append(
                f"{file.name} is damaged after {count} messages ({type(exc).__name__}: {exc}); the rest is not read"
            )
            return
        count += 1
        yield item

