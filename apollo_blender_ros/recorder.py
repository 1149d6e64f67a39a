"""The recorder node: ``ros2 run apollo_blender recorder`` / ``apollo-blender-record --ros-args -p name:=value``.

Records robot_description, joint states, markers, TF, world displays (maps, paths, poses, odometry, scans, camera
info, planned trajectories; point clouds and images when named) and extra topics into one session file
(docs/recorder.md).
``--help`` lists the parameters.
This module only wires ROS: parameters, timers, and subscriptions through :mod:`.subscriptions` (discovery, QoS
and resubscription, shared with the live engine). The decisions live in plain modules that
tests reach without rclpy: :mod:`.topics` (what to record), :mod:`.qos` (how), :mod:`.sink` (queue and writer
threads), :mod:`.status` (status line and summary), and the core's ``session.assets.AssetCollector`` (meshes).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from apollo_blender_core.errors import ApolloBlenderError, SessionError
from apollo_blender_core.session.assets import AssetCollector
from apollo_blender_ros.msgdefs import installed_msgdef
from apollo_blender_ros.node_parameters import declare_parameters
from apollo_blender_ros.pacing import Pacer
from apollo_blender_ros.parameters import (
    PARAMETERS,
    check_no_user_arguments,
    config_from_parameters,
    describe_config,
    help_requested,
    usage_text,
)
from apollo_blender_ros.qos import OfferedQos
from apollo_blender_ros.sink import SessionSink
from apollo_blender_ros.status import DurationLimit, RecordingStats, status_line, summary_lines
from apollo_blender_ros.subscriptions import (
    Subscription,
    check_graph,
    choose_qos,
    message_class,
    resubscribed_line,
    subscribe_raw,
    tf2_msgs_available,
)
from apollo_blender_ros.topics import TopicPlan, TopicSelection, check_output_writable, explicit_topics, plan_topics

EXIT_OK, EXIT_WRITE_FAILED, EXIT_BAD_CONFIG = 0, 1, 2
PROGRAM = "apollo-blender-record"
SUMMARY = ("Record robot_description, joint states, markers, TF, world displays (point clouds and images when "
           "named in heavy_topics) and extra topics into one session file (also 'ros2 run apollo_blender recorder'; "
           "docs/recorder.md).")
#: How often the polling loop takes the waiting messages (the subscriptions' history holds 10 s at 1 kHz).
POLL_PERIOD_S = 0.01

class Recorder(Node):
    """The node. Construction reads the parameters and opens the session file (errors raise before any
    subscription); :meth:`run` spins until Ctrl-C, SIGTERM, ``max_duration_s`` or a failed write."""

    def __init__(self) -> None:
        super().__init__("apollo_blender_recorder")
        values = declare_parameters(self, PARAMETERS, PROGRAM)
        self.config = config_from_parameters(values)
        self.duration = DurationLimit(int(self.config.max_duration_s * 1e9))
        self.executor_kind = str(values["executor"]).strip()
        # polling: every POLL_PERIOD_S the loop lets the executor run what is ready (timers, services, one
        # subscription), then takes every waiting message of every subscription in one batch (see run).
        self._polled: list[tuple[Any, Any]] = []
        self.output = check_output_writable(self.config.output)
        self.tf_available = tf2_msgs_available()

        from apollo_blender_core.session import SessionWriter

        writer = SessionWriter(self.output, flush_period_s=self.config.flush_period_s)
        self.stats = RecordingStats()
        assets = None
        if self.config.embed_meshes:
            assets = AssetCollector(self.config.package_paths, self.config.package_roots)
        self.sink = SessionSink(writer, self.stats, queue_size=self.config.queue_size,
                                queue_bytes=self.config.queue_bytes, assets=assets, log=self._log_from_thread)
        self._recorded: dict[str, Subscription] = {}
        self._warned: set[str] = set()
        self._thread_messages: list[str] = []
        self.started_s = time.monotonic()
        self.stop_reason: str | None = None
        self._hurry = False
        self.get_logger().info(f"recording to {self.output}")
        self.get_logger().info("parameters: " + describe_config(self.config))
        self._check_graph()
        self.create_timer(self.config.discovery_period_s, self._check_graph)
        if self.config.status_period_s > 0:
            self.create_timer(self.config.status_period_s, self._print_status)
        self.create_timer(0.2, self._watch)

    # -- graph ------------------------------------------------------------------------------------------------

    def _check_graph(self) -> None:
        check_graph(self, self._recorded, choose=self._choose, subscribe=self._subscribe,
                    info=self.get_logger().info, warning=self.get_logger().warning)

    def _choose(self, graph: dict[str, list[str]]) -> TopicSelection:
        return plan_topics(self.config, graph, subscribed=self._recorded, warned=self._warned,
                           namespace=self.get_namespace(), tf_available=self.tf_available)

    def _subscribe(self, plan: TopicPlan, offered: list[OfferedQos]) -> None:
        choice = choose_qos(plan, offered)
        old = self._recorded.get(plan.topic)
        try:
            message_class(plan.msgtype)  # installed? (before the sink gets the topic)
            if old is not None:
                callback = old.handle.callback
            else:
                qos = [p.as_rosbag2_profile() for p in offered]
                description = plan.role == "robot_description"
                try:
                    queue = self.sink.add_topic(plan.topic, plan.msgtype, qos=qos, robot_description=description)
                except SessionError:  # a type rosbags does not know: take its definition from the installed .msg
                    queue = self.sink.add_topic(plan.topic, plan.msgtype, qos=qos, robot_description=description,
                                                msgdef=installed_msgdef(plan.msgtype))
                callback = self._within_duration(queue)
        except ApolloBlenderError as exc:
            key = f"subscribe:{plan.topic}"
            if key not in self._warned:
                self._warned.add(key)
                self.get_logger().warning(f"not recording {plan.topic}: {exc}")
            return
        counter = self.stats.topics[plan.topic]

        def on_lost(info: Any) -> None:  # DDS saw a gap: messages that never reached the recorder
            counter.dds_lost += int(info.total_count_change)

        # rclpy 9.1's EventsExecutor deadlocks taking frequent message_lost events under load (the DDS reader's
        # mutex against the GIL, seen at max rate): count DDS-level loss only with the SingleThreadedExecutor.
        events = SubscriptionEventCallbacks(message_lost=on_lost) if self.executor_kind == "single_threaded" else None
        subscription = subscribe_raw(self, plan, choice, callback, event_callbacks=events)
        if self.executor_kind == "polling":
            self._polled.append((subscription, callback))
        if old is not None:
            self._polled = [(s, c) for s, c in self._polled if s is not old.handle]
            self.destroy_subscription(old.handle)
            self.get_logger().warning(resubscribed_line(plan, choice))
        else:
            self.get_logger().info(f"recording {plan.topic} [{plan.msgtype}] qos {choice.describe()}")
        self._recorded[plan.topic] = Subscription(plan, subscription, choice, offered,
                                                  None if old is None else old.matched)

    def _within_duration(self, queue: Any) -> Any:
        """``queue`` itself, or with ``max_duration_s`` set, a callback that passes on only the messages received
        within ``max_duration_s`` of the first one."""
        if not self.duration.limit_ns:
            return queue
        admits, now_ns = self.duration.admits, time.time_ns

        def within_duration(data: bytes) -> None:
            if admits(now_ns()):
                queue(data)

        return within_duration

    # -- periodic ---------------------------------------------------------------------------------------------

    def _log_from_thread(self, text: str) -> None:
        self._thread_messages.append(text)  # logged from the executor thread by _watch

    def _watch(self) -> None:
        while self._thread_messages:
            text = self._thread_messages.pop(0)
            if text.startswith("warning: "):
                self.get_logger().warning(text[len("warning: "):])
            else:
                self.get_logger().info(text)
        if self.sink.failed is not None and self.stop_reason is None:
            self.stop_reason = self.sink.failed
        if self.stop_reason is None and self.duration.expired(time.time_ns()):
            self.stop_reason = "max_duration_s"

    def _file_bytes(self) -> int:
        try:
            return os.path.getsize(self.output)
        except OSError:
            return 0

    def _print_status(self) -> None:
        elapsed = time.monotonic() - self.started_s
        self.get_logger().info(
            status_line(self.stats, elapsed_s=elapsed, now_s=time.monotonic(), queued=self.sink.queued,
                        file_bytes=self._file_bytes())
        )

    # -- lifecycle --------------------------------------------------------------------------------------------

    def request_stop(self, reason: str) -> None:
        """Ask :meth:`run` to stop (signal handlers call this); a second request skips the final drain."""
        if self.stop_reason is None:
            self.stop_reason = reason
        else:
            self._hurry = True

    def run(self) -> None:
        """Spin until SIGINT/SIGTERM, ``max_duration_s`` or a failed write, then briefly drain what DDS has
        already delivered, so a message received before the signal is also in the file."""
        if self.executor_kind == "events":
            from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]

            executor: Any = EventsExecutor()
        else:
            executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(self)
        polling = self.executor_kind == "polling"
        try:
            # spin() of the EventsExecutor hangs after SIGINT; spin_once with a timeout notices the stop.
            pacer = Pacer(POLL_PERIOD_S)
            while rclpy.ok() and self.stop_reason is None:
                if polling:
                    # one wait-set pass per period instead of one per message: the per-message cost is then
                    # only the take (an executor spends ~0.4 ms per message on its own bookkeeping)
                    executor.spin_once(timeout_sec=0.0)
                    self._poll()
                    pacer.wait()
                else:
                    executor.spin_once(timeout_sec=0.1)
            if self.sink.failed is None and self.stop_reason != "max_duration_s":  # later messages are refused
                self._drain(executor)
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=1.0)

    def _poll(self, most: int = 20_000) -> None:
        """Take every message waiting in each polled subscription (at most ``most`` each, to keep timers on time).

        One ``take_message`` per message and no wait-set per message: at 1 kHz this costs a small fraction of
        an executor's per-message overhead, and unlike the EventsExecutor it cannot miss a wake-up.
        """
        for subscription, callback in self._polled:
            handle, msg_type = subscription.handle, subscription.msg_type
            with handle:
                for _ in range(most):
                    taken = handle.take_message(msg_type, True)
                    if taken is None:
                        break
                    callback(taken[0])

    def _drain(self, executor: Any, *, quiet_s: float = 0.3, most_s: float = 2.0) -> None:
        """Keep taking messages until none arrived for ``quiet_s`` (at most ``most_s``)."""
        start = last_change = time.monotonic()
        seen = self.stats.received
        while rclpy.ok() and not self._hurry:
            now = time.monotonic()
            if now - last_change >= quiet_s or now - start >= most_s:
                return
            executor.spin_once(timeout_sec=0.05)
            self._poll()
            if self.stats.received != seen:
                seen, last_change = self.stats.received, time.monotonic()

    def finish(self) -> int:
        """Drain the queue, close the file, print the summary; returns the exit code."""
        elapsed = time.monotonic() - self.started_s
        for sub in list(self._recorded.values()):
            self.destroy_subscription(sub.handle)
        self._polled.clear()
        error = self.sink.failed
        try:
            self.sink.close()
        except ApolloBlenderError as exc:
            error = error or str(exc)
        error = error or self.sink.failed
        seen = set(self.stats.topics)
        never = [t for t in explicit_topics(self.config, self.get_namespace()) if t not in seen]
        lines = summary_lines(self.stats, path=str(self.output), elapsed_s=elapsed, file_bytes=self._file_bytes(),
                              never_seen=never, error=error, stopped_by=self.stop_reason)
        print("\n".join(lines), file=sys.stderr, flush=True)
        return EXIT_WRITE_FAILED if error else EXIT_OK


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``recorder`` / ``apollo-blender-record``; returns the exit code (0 ok or ``--help``, 1 write
    failed, 2 bad parameters or unwritable output). ``args`` excludes the program name (default: ``sys.argv``)."""
    argv = list(args) if args is not None else sys.argv[1:]
    if help_requested(argv):
        print(usage_text(PROGRAM, SUMMARY, PARAMETERS, "-p output:=experiment.mcap -p max_duration_s:=60"))
        return EXIT_OK
    try:
        check_no_user_arguments(argv, PROGRAM)
    except ApolloBlenderError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_BAD_CONFIG
    # Our own SIGINT/SIGTERM handlers: rclpy's would shut the context down at once, dropping what DDS has
    # delivered but the executor has not taken yet; ours stop the loop, drain, then close the file.
    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    node: Recorder | None = None
    code = EXIT_OK

    def on_signal(signum: int, _frame: object) -> None:
        if node is None:
            raise KeyboardInterrupt
        node.request_stop(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = Recorder()
        try:
            node.run()
        finally:
            # a signal while the file is being completed must not leave it without its summary
            for sig in previous:
                signal.signal(sig, signal.SIG_IGN)
            code = node.finish()
    except ApolloBlenderError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_CONFIG
    except KeyboardInterrupt:
        code = EXIT_OK  # interrupted while starting: nothing was recorded
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


if __name__ == "__main__":
    sys.exit(main())
