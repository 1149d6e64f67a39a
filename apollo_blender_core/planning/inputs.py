"""What replay planning reads from a session: :class:`~apollo_blender_core.session.Session` has all of it, and a
smaller object (a test's, the live mirror's) passes when it has these fields.

Each member is a read-only property, so a dataclass field of a narrower type (``JointTrajectory`` for
``JointTrajectory | None``, a list for a ``Sequence``) satisfies it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.planning.markers.model import MarkerEventLike

__all__ = ["JointStatesLike", "RobotDescriptions", "RobotDescriptionsLike", "SessionLike", "TopicLike", "TransformTree"]


class TopicLike(Protocol):
    """One topic of a session (``session.reader.TopicInfo``): its name and type, message count, first and last
    log time and QoS YAML."""

    @property
    def name(self) -> str: ...
    @property
    def type(self) -> str: ...
    @property
    def count(self) -> int: ...
    @property
    def first_ns(self) -> int: ...
    @property
    def last_ns(self) -> int: ...
    @property
    def qos(self) -> str: ...


class JointStatesLike(Protocol):
    """Joint positions over time (``session.JointTrajectory``): ``stamps_ns`` (T,) log times, ``names`` (N,),
    ``positions`` (T, N) radians/metres."""

    @property
    def stamps_ns(self) -> ArrayLike: ...
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def positions(self) -> ArrayLike: ...


class TransformTree(Protocol):
    """A TF tree queryable at log times (``session.TFBuffer``)."""

    @property
    def frames(self) -> list[str]: ...
    def roots(self) -> list[str]: ...
    def lookup_many(self, target_frame: str, source_frame: str, stamps_ns: NDArray[np.int64]
                    ) -> NDArray[np.float64] | None: ...


class SessionLike(Protocol):
    """What :func:`~apollo_blender_core.planning.replay_plan.plan_replay` reads: the log-time span, the topics, joint
    states, TF, markers and the problems already found."""

    @property
    def start_ns(self) -> int: ...
    @property
    def end_ns(self) -> int: ...
    @property
    def topics(self) -> Mapping[str, TopicLike]: ...
    @property
    def joint_states(self) -> JointStatesLike | None: ...
    @property
    def tf(self) -> TransformTree | None: ...
    @property
    def markers(self) -> Sequence[MarkerEventLike]: ...
    @property
    def problems(self) -> Sequence[str]: ...


class RobotDescriptionsLike(Protocol):
    """What :func:`~apollo_blender_core.planning.replay_robots.robots_for_replay` reads: every
    ``(log_ns, URDF text)`` published on ``/robot_description`` and the mesh files attached (path -> bytes)."""

    @property
    def robot_descriptions(self) -> Sequence[tuple[int, str]]: ...
    @property
    def assets(self) -> Mapping[str, bytes]: ...


@dataclass(frozen=True)
class RobotDescriptions:
    """Robot descriptions without a session around them (e.g. one received live): a :class:`RobotDescriptionsLike`."""

    robot_descriptions: Sequence[tuple[int, str]]
    assets: Mapping[str, bytes] = field(default_factory=dict)
