"""Choosing a subscription's QoS from the QoS its publishers offer, the way ``ros2 bag record`` does.

A RELIABLE subscription silently never matches a BEST_EFFORT publisher, and a TRANSIENT_LOCAL subscription never
matches a VOLATILE publisher. So a recorder asks for RELIABLE only when every publisher offers it and for
TRANSIENT_LOCAL only when every publisher offers it; then it matches all of them. Pure Python (no rclpy): the
node converts rclpy's enums to the names used here (``"reliable"``, ``"best_effort"``, ``"transient_local"``,
``"volatile"``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

RELIABLE = "reliable"
BEST_EFFORT = "best_effort"
TRANSIENT_LOCAL = "transient_local"
VOLATILE = "volatile"


@dataclass(frozen=True)
class OfferedQos:
    """What one publisher offers (names as in rosbag2's metadata; anything else counts as unknown)."""

    reliability: str
    durability: str
    depth: int = 0
    history: str = "keep_last"

    def as_rosbag2_profile(self) -> dict[str, Any]:
        """This profile as one entry of rosbag2's ``offered_qos_profiles`` (the session writer fills the rest)."""
        profile: dict[str, Any] = {"reliability": self.reliability, "durability": self.durability}
        if self.history in ("keep_last", "keep_all"):
            profile["history"] = self.history
        if self.depth > 0:
            profile["depth"] = self.depth
        return profile


@dataclass(frozen=True)
class SubscriptionQos:
    """The QoS to subscribe with: ``depth`` messages of KEEP_LAST history."""

    reliable: bool
    transient_local: bool
    depth: int

    def describe(self) -> str:
        """Short text for logs, e.g. ``reliable/volatile/1000``."""
        return (
            f"{RELIABLE if self.reliable else BEST_EFFORT}/"
            f"{TRANSIENT_LOCAL if self.transient_local else VOLATILE}/{self.depth}"
        )

    def matches(self, offered: OfferedQos) -> bool:
        """Whether a publisher offering ``offered`` is compatible with this subscription."""
        if self.reliable and offered.reliability != RELIABLE:
            return False
        return not (self.transient_local and offered.durability != TRANSIENT_LOCAL)


def adapt_qos(offered: Iterable[OfferedQos], *, depth: int, latched: bool = False) -> SubscriptionQos:
    """The subscription QoS that matches every publisher in ``offered``.

    Args:
        offered: the publishers' QoS (``node.get_publishers_info_by_topic``), possibly none yet.
        depth: KEEP_LAST history depth (1000 keeps a 1 kHz topic lossless on a busy machine).
        latched: a topic whose last message matters most (``robot_description``, ``/tf_static``): with no
            publisher known yet ask for RELIABLE + TRANSIENT_LOCAL, what such publishers offer.

    Returns:
        RELIABLE when every publisher is reliable (or none is known), else BEST_EFFORT; TRANSIENT_LOCAL when
        every publisher is transient-local (or, for ``latched``, none is known), else VOLATILE.
    """
    if depth < 1:
        raise ValueError(f"QoS depth must be >= 1, got {depth}")
    profiles = list(offered)
    if not profiles:
        return SubscriptionQos(reliable=True, transient_local=latched, depth=depth)
    reliable = all(p.reliability == RELIABLE for p in profiles)
    transient_local = all(p.durability == TRANSIENT_LOCAL for p in profiles)
    return SubscriptionQos(reliable=reliable, transient_local=transient_local, depth=depth)


def needs_new_subscription(current: SubscriptionQos, offered: Sequence[OfferedQos]) -> bool:
    """Whether a publisher appeared that ``current`` cannot match (a best-effort or volatile one)."""
    return any(not current.matches(p) for p in offered)
