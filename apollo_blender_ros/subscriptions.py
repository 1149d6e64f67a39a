"""Subscribing to the topics of a running ROS graph (rclpy), the one way the recorder and the live engine do it.

:func:`check_graph` runs every discovery period: it asks the graph for topics, lets the caller choose the new ones
(:func:`apollo_blender_ros.topics.plan_topics`), subscribes to each as soon as a publisher says which QoS it offers
(QoS adapted to the publishers by :mod:`apollo_blender_ros.qos`), subscribes again when a publisher with other QoS
appears, and reports each change in the count of matched publishers. Every subscription takes raw CDR.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from apollo_blender_core.errors import SessionError
from apollo_blender_ros.qos import (
    BEST_EFFORT,
    RELIABLE,
    TRANSIENT_LOCAL,
    VOLATILE,
    OfferedQos,
    SubscriptionQos,
    adapt_qos,
    needs_new_subscription,
)
from apollo_blender_ros.topics import TopicPlan, TopicSelection

_RELIABILITY = {ReliabilityPolicy.RELIABLE: RELIABLE, ReliabilityPolicy.BEST_EFFORT: BEST_EFFORT}
_DURABILITY = {DurabilityPolicy.TRANSIENT_LOCAL: TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE: VOLATILE}


def tf2_msgs_available() -> bool:
    """Whether ``tf2_msgs`` imports (it is not on PyPI: tools/build_tf2_msgs.sh builds it)."""
    try:
        importlib.import_module("tf2_msgs.msg")
    except ImportError:
        return False
    return True


def message_class(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Type``.

    Raises:
        SessionError: the package is not installed.
    """
    pkg, _, name = msgtype.replace("/msg/", "/").partition("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise SessionError(f"message type {msgtype} is not installed (no Python module {pkg}.msg.{name})") from None


def to_rclpy_qos(choice: SubscriptionQos) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=choice.depth,
        reliability=ReliabilityPolicy.RELIABLE if choice.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if choice.transient_local else DurabilityPolicy.VOLATILE,
    )


def offered_qos(node: Any, topic: str) -> list[OfferedQos]:
    """What each publisher of ``topic`` offers (``node``'s own publishers left out)."""
    return [OfferedQos(reliability=_RELIABILITY.get(info.qos_profile.reliability, "unknown"),
                       durability=_DURABILITY.get(info.qos_profile.durability, "unknown"),
                       depth=int(info.qos_profile.depth),
                       history="keep_all" if info.qos_profile.history == HistoryPolicy.KEEP_ALL else "keep_last")
            for info in node.get_publishers_info_by_topic(topic)
            if (info.node_name, info.node_namespace) != (node.get_name(), node.get_namespace())]


@dataclass
class Subscription:
    """One subscribed topic: what to take (``plan``), the QoS chosen and what the publishers offered, the rclpy
    subscription (``handle``) and its count of matched publishers when last reported (None: never)."""

    plan: TopicPlan
    handle: Any
    qos: SubscriptionQos
    offered: list[OfferedQos]
    matched: int | None = None


def choose_qos(plan: TopicPlan, offered: Sequence[OfferedQos]) -> SubscriptionQos:
    """The QoS to subscribe to ``plan``'s topic with, adapted to what its publishers offer."""
    return adapt_qos(list(offered), depth=plan.depth, latched=plan.latched)


def subscribe_raw(node: Any, plan: TopicPlan, choice: SubscriptionQos, callback: Callable[[bytes], None], *,
                  event_callbacks: Any = None) -> Any:
    """A subscription of ``node`` to ``plan``'s topic taking raw CDR with QoS ``choice``.

    Raises:
        SessionError: the message type is not installed.
    """
    return node.create_subscription(message_class(plan.msgtype), plan.topic, callback, to_rclpy_qos(choice),
                                    raw=True, event_callbacks=event_callbacks)


def resubscribed_line(plan: TopicPlan, choice: SubscriptionQos) -> str:
    return (f"{plan.topic}: a publisher with other QoS appeared; resubscribed as {choice.describe()} (messages in "
            "flight during the switch may be lost)")


def check_graph(node: Any, subscriptions: Mapping[str, Subscription], *,
                choose: Callable[[dict[str, list[str]]], TopicSelection],
                subscribe: Callable[[TopicPlan, list[OfferedQos]], None],
                info: Callable[[str], object], warning: Callable[[str], object]) -> None:
    """One discovery round: ``choose`` picks the new topics of the graph (``{topic: [types]}``), ``subscribe`` is
    called for each once a publisher offers a QoS, and again for a subscribed topic whose publishers now need other
    QoS; changes in matched publishers go to ``info``, ``choose``'s warnings to ``warning``."""
    graph = {name: list(types) for name, types in node.get_topic_names_and_types()}
    selection = choose(graph)
    for text in selection.warnings:
        warning(text)
    for plan in selection.plans:
        offered = offered_qos(node, plan.topic)
        if offered:  # only subscribers so far: subscribe once a publisher says which QoS it offers
            subscribe(plan, offered)
    for topic, sub in list(subscriptions.items()):
        offered = offered_qos(node, topic)
        if needs_new_subscription(sub.qos, offered):
            subscribe(sub.plan, offered)
            continue
        sub.offered = offered or sub.offered
        # the subscription's own view of its matched publishers: what has really connected (the graph can list a
        # publisher before the two endpoints have matched)
        matched = sub.handle.get_publisher_count()
        if matched != sub.matched:
            sub.matched = matched
            info(f"{topic}: {matched} publisher{'s' if matched != 1 else ''} matched")
