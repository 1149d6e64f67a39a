"""The live engine: subscribes like the recorder, and each :meth:`LiveEngine.step` returns a ready frame.

Topics are chosen and subscribed by the recorder's own code (:mod:`apollo_blender_ros.subscriptions`: topics by
:mod:`apollo_blender_ros.topics`, QoS adapted to the publishers, raw CDR, ``/robot_description`` transient-local).
Nothing runs in the background: the caller steps the engine (a ``bpy.app.timers`` callback at the viewport's rate in
Blender, a loop headless). A step takes every message waiting in every subscription (one take per message, no wait
set: the executor runs, without blocking, only when the graph is asked for new topics), so nothing is left behind:
the view uses the newest message of each topic
(:mod:`apollo_blender_core.live.mirror`) and a recording gets every one of them, through the
recorder's queue and writer thread (:class:`~apollo_blender_ros.sink.SessionSink`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from apollo_blender_core.errors import ApolloBlenderError, SessionError
from apollo_blender_core.live.mirror import LiveFrame, Mirror, RobotBuilder
from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.picture import PictureCamera
from apollo_blender_core.session.assets import AssetCollector
from apollo_blender_ros.isolation import FASTDDS_PROFILE
from apollo_blender_ros.live import DISCOVERY_RANGES
from apollo_blender_ros.msgdefs import installed_msgdef
from apollo_blender_ros.qos import OfferedQos
from apollo_blender_ros.sink import SessionSink
from apollo_blender_ros.status import RecordingStats, summary_lines
from apollo_blender_ros.subscriptions import (
    Subscription,
    check_graph,
    choose_qos,
    message_class,
    offered_qos,
    resubscribed_line,
    subscribe_raw,
    tf2_msgs_available,
)
from apollo_blender_ros.topics import (
    DISPLAY_TYPES,
    HEAVY_DISPLAY_TYPES,
    JOINT_STATE_TYPE,
    LIVE_TOPICS,
    MARKER_ARRAY_TYPE,
    MARKER_TYPE,
    RecorderConfig,
    TopicPlan,
    TopicSelection,
    check_output_writable,
    plan_topics,
)

#: Most messages one step takes from one subscription (the history holds 10 s at 1 kHz; the rest waits a step).
MAX_TAKE = 20_000


@dataclass(frozen=True)
class LiveSettings:
    """What to connect to and what to mirror.

    Attributes:
        domain_id: ROS domain (None: ``ROS_DOMAIN_ID``, else 0).
        discovery_range: one of :data:`DISCOVERY_RANGES` (``localhost``: nothing leaves this machine).
        topics: topics to mirror (empty: ``/robot_description``, ``/joint_states``, every Marker, MarkerArray and
            display topic, and TF).
        package_paths: ``{pkg: folder}`` for the robot's ``package://`` meshes (then the ament index).
        display_options: how the world displays look, decay and are thinned (as for replay).
        fixed_frame: the scene's frame (None: the TF root holding the robot).
        discovery_period_s: how often the ROS graph is asked for new topics.
        cache_root: the URDD cache (None: the replay's default).
    """

    domain_id: int | None = None
    discovery_range: str = "localhost"
    topics: tuple[str, ...] = ()
    package_paths: Mapping[str, Path] = field(default_factory=dict)
    display_options: DisplayOptions = field(default_factory=DisplayOptions)
    fixed_frame: str | None = None
    discovery_period_s: float = 0.5
    cache_root: Path | None = None

    def __post_init__(self) -> None:
        if self.discovery_range not in DISCOVERY_RANGES:
            raise SessionError(f"discovery range {self.discovery_range!r} is not one of {', '.join(DISCOVERY_RANGES)}")
        if self.domain_id is not None and not 0 <= self.domain_id <= 232:
            raise SessionError(f"ROS domain id {self.domain_id} is out of range: use 0..232 (usually 0..101)")


@dataclass
class TopicStatus:
    """One mirrored topic, for the panel's list."""

    topic: str
    msgtype: str
    role: str
    received: int
    rate_hz: float
    publishers: int


@dataclass
class LiveStatus:
    """Counts for the status line: ``messages_per_s`` over the last second, ``latency_ms`` from the newest joint
    state's header stamp to the frame being ready, ``dropped`` messages a recording could not keep."""

    connected: bool
    messages_per_s: float
    latency_ms: float | None
    received: int
    dropped: int
    recording: Path | None


@dataclass
class _Subscription(Subscription):
    """A mirrored topic: its messages waiting for the step, counts, and where a recording takes them."""

    matched: int | None = 0
    pending: list[bytes] = field(default_factory=list)
    received: int = 0
    record: Callable[[bytes], None] | None = None
    last: bytes | None = None  # the newest message of a latched topic, for a recording started later
    rate_hz: float = 0.0
    _window_start: int = 0


def apply_discovery_range(discovery_range: str, env: Any = os.environ) -> None:
    """Set the variables ROS 2 reads at initialisation for ``discovery_range`` (Kilted and older distros)."""
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range.upper()
    env["ROS_LOCALHOST_ONLY"] = "1" if discovery_range == "localhost" else "0"
    if discovery_range == "localhost":
        env.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(FASTDDS_PROFILE))


def topic_config(topics: Sequence[str], graph: Mapping[str, Sequence[str]]) -> RecorderConfig:
    """The recorder's topic selection for ``topics`` (empty: its defaults), each named topic under the role of
    its type in ``graph`` (topics not in the graph yet are picked up once they are)."""
    if not topics:
        return LIVE_TOPICS
    named = [t if t.startswith("/") else f"/{t}" for t in topics]

    def of_type(*msgtypes: str) -> tuple[str, ...]:
        return tuple(t for t in named if set(msgtypes).intersection(graph.get(t, ())))

    return RecorderConfig(output=Path("live"),
                          robot_description_topic="/robot_description" if "/robot_description" in named else "",
                          joint_states_topics=of_type(JOINT_STATE_TYPE), marker_topics=of_type(MARKER_TYPE),
                          marker_array_topics=of_type(MARKER_ARRAY_TYPE), display_topics=of_type(*DISPLAY_TYPES),
                          heavy_topics=of_type(*HEAVY_DISPLAY_TYPES),
                          record_tf="/tf" in named or "/tf_static" in named)


class LiveEngine:
    """Connect with :meth:`connect`, call :meth:`step` at the view's rate, record with :meth:`start_recording` /
    :meth:`stop_recording`, and :meth:`close` at the end.

    Args:
        settings: what to connect to and mirror.
        log: called with info and ``warning: ...`` lines.
    """

    def __init__(self, settings: LiveSettings | None = None, *, log: Callable[[str], None] = print) -> None:
        self.settings = settings or LiveSettings()
        self.log = log
        self.mirror = Mirror(RobotBuilder(self.settings.package_paths, cache_root=self.settings.cache_root, log=log),
                             fixed_frame=self.settings.fixed_frame, display_options=self.settings.display_options)
        self._context: Any = None
        self._node: Any = None
        self._executor: Any = None
        self._subscriptions: dict[str, _Subscription] = {}
        self._warned: set[str] = set()
        self._next_discovery = 0.0
        self._sink: SessionSink | None = None
        self._recording: Path | None = None
        self._recording_started = 0.0
        self._received = 0
        self._rate_window = (time.monotonic(), 0)
        self._messages_per_s = 0.0
        self._latency_ms: float | None = None
        self._joint_stamp_ns = 0
        self._tf_available = tf2_msgs_available()

    # -- connection -------------------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._node is not None

    def connect(self) -> None:
        """Join the ROS graph (its own rclpy context: nothing else in the process is affected)."""
        if self.connected:
            return
        apply_discovery_range(self.settings.discovery_range)
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=self.settings.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self._context = context
        self._node = rclpy.create_node("apollo_blender_live", context=context, start_parameter_services=False)
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self._node)
        self._next_discovery = 0.0
        self.log(f"live: connected to ROS domain {self._context.get_domain_id()} "
                 f"({self.settings.discovery_range} discovery)")

    def close(self) -> None:
        """Stop a recording, leave the graph."""
        if self._recording is not None:
            self.stop_recording()
        if self._node is None:
            return
        for sub in self._subscriptions.values():
            self._node.destroy_subscription(sub.handle)
        self._subscriptions.clear()
        self._executor.remove_node(self._node)
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)
        self._node = self._executor = self._context = None
        self.log("live: disconnected")

    # -- stepping ---------------------------------------------------------------------------------------------
    def step(self, camera: PictureCamera | None = None) -> LiveFrame:
        """Take every waiting message, hand them to the recording and the mirror; returns the ready frame, its
        display sizes in pixels measured from ``camera`` (the view's, e.g. ``LiveView.picture_camera()``)."""
        if not self.connected:
            raise SessionError("the live engine is not connected: call connect() first")
        now = time.monotonic()
        if now >= self._next_discovery:
            self._discover()
            self._next_discovery = now + self.settings.discovery_period_s
            # events (a QoS mismatch's warning) as often as discovery: an executor's wait set costs more than
            # every take of a step; a subscription callback it runs lands in `pending` like a take
            self._executor.spin_once(timeout_sec=0.0)
        now_ns = time.time_ns()
        for topic, sub in self._subscriptions.items():
            self._take(sub)
            if sub.pending:
                self.mirror.feed(sub.plan.role, topic, sub.pending, now_ns=now_ns, msgtype=sub.plan.msgtype)
                sub.pending = []
        frame = self.mirror.frame(camera=camera)
        self._count(frame)
        return frame

    def _take(self, sub: _Subscription) -> None:
        handle, msg_type = sub.handle.handle, sub.handle.msg_type
        with handle:
            for _ in range(MAX_TAKE):
                taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                self._on_message(sub, taken[0])

    def _on_message(self, sub: _Subscription, data: bytes) -> None:
        sub.received += 1
        sub.pending.append(data)
        if sub.record is not None:
            sub.record(data)
        if sub.plan.latched:
            sub.last = data

    def _count(self, frame: LiveFrame) -> None:
        self._received += frame.taken
        if frame.joint_stamp_ns != self._joint_stamp_ns:  # a new joint state in this step
            self._joint_stamp_ns = frame.joint_stamp_ns
            self._latency_ms = (frame.ready_ns - frame.joint_stamp_ns) / 1e6 if frame.joint_stamp_ns else None
        start, count = self._rate_window
        now = time.monotonic()
        if now - start >= 1.0:
            self._messages_per_s = (self._received - count) / (now - start)
            for sub in self._subscriptions.values():
                sub.rate_hz = (sub.received - sub._window_start) / (now - start)
                sub._window_start = sub.received
            self._rate_window = (now, self._received)

    # -- topics -----------------------------------------------------------------------------------------------
    def _discover(self) -> None:
        check_graph(self._node, self._subscriptions, choose=self._choose, subscribe=self._subscribe,
                    info=lambda text: self.log(f"live: {text}"), warning=lambda text: self.log(f"warning: {text}"))

    def _choose(self, graph: dict[str, list[str]]) -> TopicSelection:
        return plan_topics(topic_config(self.settings.topics, graph), graph, subscribed=self._subscriptions,
                           warned=self._warned, tf_available=self._tf_available)

    def _subscribe(self, plan: TopicPlan, offered: list[OfferedQos]) -> None:
        choice = choose_qos(plan, offered)
        try:
            message_class(plan.msgtype)
        except ApolloBlenderError as exc:
            if plan.topic not in self._warned:
                self._warned.add(plan.topic)
                self.log(f"warning: not mirroring {plan.topic}: {exc}")
            return
        old = self._subscriptions.get(plan.topic)
        sub = _Subscription(plan, None, choice, offered)
        sub.handle = subscribe_raw(self._node, plan, choice, lambda data: self._on_message(sub, data))
        if old is not None:
            self._take(old)  # what the old subscription still holds goes first
            sub.pending, sub.received, sub.record, sub.last = old.pending, old.received, old.record, old.last
            sub.matched = old.matched
            self._node.destroy_subscription(old.handle)
            self.log(f"live: {resubscribed_line(plan, choice)}")
        else:
            self.log(f"live: mirroring {plan.topic} [{plan.msgtype}] qos {choice.describe()}")
            if self._sink is not None:
                sub.record = self._sink_topic(sub)
        self._subscriptions[plan.topic] = sub

    def topics(self) -> list[TopicStatus]:
        """The mirrored topics with their counts, rates (last second) and matched publishers."""
        return [TopicStatus(topic, sub.plan.msgtype, sub.plan.role, sub.received, sub.rate_hz,
                            sub.handle.get_publisher_count()) for topic, sub in sorted(self._subscriptions.items())]

    def status(self) -> LiveStatus:
        dropped = self._sink.stats.dropped if self._sink is not None else 0
        return LiveStatus(self.connected, self._messages_per_s, self._latency_ms, self._received, dropped,
                          self._recording)

    # -- recording --------------------------------------------------------------------------------------------
    @property
    def recording(self) -> Path | None:
        """The session file being written, or None."""
        return self._recording

    def start_recording(self, path: str | os.PathLike[str], *, flush_period_s: float = 1.0) -> Path:
        """Write every message from now on into the session ``path`` (as the recorder would, meshes embedded);
        the newest message of each latched topic (the description, ``/tf_static``) goes in first.

        Raises:
            SessionError: already recording, or the file cannot be written.
        """
        from apollo_blender_core.session import SessionWriter

        if self._recording is not None:
            raise SessionError(f"already recording to {self._recording}; stop that recording first")
        output = check_output_writable(Path(path))
        writer = SessionWriter(output, flush_period_s=flush_period_s)
        self._sink = SessionSink(writer, RecordingStats(), assets=AssetCollector(self.settings.package_paths),
                                 log=self.log)
        self._recording, self._recording_started = output, time.monotonic()
        for sub in self._subscriptions.values():
            sub.record = self._sink_topic(sub)
            if sub.record is not None and sub.last is not None:
                sub.record(sub.last)
        self.log(f"live: recording to {output}")
        return output

    def _sink_topic(self, sub: _Subscription) -> Callable[[bytes], None] | None:
        assert self._sink is not None
        plan = sub.plan
        qos = [p.as_rosbag2_profile() for p in sub.offered or offered_qos(self._node, plan.topic)]
        description = plan.role == "robot_description"
        try:
            try:
                return self._sink.add_topic(plan.topic, plan.msgtype, qos=qos, robot_description=description)
            except SessionError:  # a type rosbags does not know: its definition from the installed .msg
                return self._sink.add_topic(plan.topic, plan.msgtype, qos=qos, robot_description=description,
                                            msgdef=installed_msgdef(plan.msgtype))
        except ApolloBlenderError as exc:
            self.log(f"warning: not recording {plan.topic}: {exc}")
            return None

    def stop_recording(self) -> Path:
        """Finish the session file (queue written, meshes embedded, loss figures) and return its path.

        Raises:
            SessionError: not recording, or the file could not be completed (what was written stays readable).
        """
        if self._recording is None or self._sink is None:
            raise SessionError("not recording")
        for sub in self._subscriptions.values():
            if sub.record is not None:
                self._take(sub)  # what has arrived by now belongs to the recording
                sub.record = None
        sink, path = self._sink, self._recording
        self._sink, self._recording = None, None
        try:
            sink.close()
        finally:
            size = path.stat().st_size if path.exists() else 0
            elapsed = time.monotonic() - self._recording_started
            for line in summary_lines(sink.stats, path=str(path), elapsed_s=elapsed, file_bytes=size, never_seen=[],
                                      error=sink.failed):
                self.log(line)
        if sink.failed:
            raise SessionError(f"the recording {path} failed: {sink.failed}")
        return path
