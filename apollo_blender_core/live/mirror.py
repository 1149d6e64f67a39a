"""What the live view shows, from the raw messages of each step (pure: numpy, no rclpy).

:class:`Mirror` is fed the raw CDR messages the engine took in one step, topic by topic and in arrival order, and
returns a :class:`LiveFrame`: the newest position of every joint in the robot's DoF order, the robot's base from
the newest transforms, the current markers (:mod:`.markers`) and world displays (:mod:`.display_mirror`), each planned
as replay plans it. Everything older in the step is superseded
(latest wins), so a 1 kHz topic never builds a backlog at the viewport's rate. A new ``robot_description`` is
built in a background thread (meshes embedded as a recording would, URDD from the replay cache) and shows up in
a later frame with a new ``robot_version``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ApolloBlenderError
from apollo_blender_core.live.display_mirror import DisplayMirror
from apollo_blender_core.live.marker_mirror import LiveMarker, MarkerKey, MarkerMirror
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.planning.displays import DisplayOptions, DisplayTrack
from apollo_blender_core.planning.inputs import RobotDescriptions
from apollo_blender_core.planning.picture import PictureCamera
from apollo_blender_core.planning.replay_robots import RobotSource, robots_for_replay
from apollo_blender_core.session.assets import AssetCollector
from apollo_blender_core.session.decode.jointstate import JointStateLayouts, decode_joint_states
from apollo_blender_core.session.decode.string_msg import decode_string_cdr
from apollo_blender_core.session.decode.tf import NewestTF

FloatArray = NDArray[np.float64]


@dataclass
class LiveFrame:
    """One step's ready arrays.

    Attributes:
        robot: the robot to show (model + URDD chain), None until a description was built.
        robot_version: changes each time a new description was built (the view respawns).
        q: ``(robot.num_dofs,)`` newest joint positions in the robot's DoF order (zero where never published);
            None without a robot.
        T_fixed_root: ``(4, 4)`` the robot's root link in ``fixed_frame`` from the newest transforms (identity
            when TF does not reach it).
        joint_stamp_ns: ``header.stamp`` of the newest joint state (0: none yet, or unset by the publisher).
        joint_messages: joint state messages received so far; the newest is the last of them.
        markers: every marker shown now; ``changed_markers`` / ``removed_markers`` what differs from the frame
            before.
        marker_stamp_ns: newest ``header.stamp`` among the markers received.
        displays: the planned display of every display topic shown now (replay's ``DisplayTrack``, its elements
            shown on every frame); ``changed_displays`` / ``removed_displays`` the topics that differ from the
            frame before.
        taken: messages taken in this step; ``ready_ns`` wall time the frame was ready.
    """

    robot: RobotSource | None
    robot_version: int
    q: FloatArray | None
    T_fixed_root: FloatArray
    fixed_frame: str
    joint_stamp_ns: int
    joint_messages: int
    markers: dict[MarkerKey, LiveMarker]
    changed_markers: list[MarkerKey] = field(default_factory=list)
    removed_markers: list[MarkerKey] = field(default_factory=list)
    marker_stamp_ns: int = 0
    displays: dict[str, DisplayTrack] = field(default_factory=dict)
    changed_displays: list[str] = field(default_factory=list)
    removed_displays: list[str] = field(default_factory=list)
    taken: int = 0
    ready_ns: int = 0


class JointMirror:
    """The newest finite position of every joint name, from JointState messages of any topics: of the messages
    of one step only the newest of each layout (frame id and names) is read (latest wins)."""

    def __init__(self) -> None:
        self.values: dict[str, float] = {}
        self.stamp_ns = 0
        self.messages = 0
        self._layouts = JointStateLayouts()

    def feed(self, datas: Sequence[bytes]) -> None:
        self.messages += len(datas)
        newest: dict[int, tuple[Any, int]] = {}  # id of a remembered layout -> (it, index of its newest message)
        others: list[int] = []  # messages read by the batch decoder
        for i in reversed(range(len(datas))):
            layout = self._layouts.of(datas[i])
            if layout is None:
                others.append(i)
            elif id(layout) not in newest:
                newest[id(layout)] = layout, i
        # (arrival index, names, stamp, positions): applied in arrival order, so the newest message wins
        rows = [(i, layout.names, *self._layouts.read(layout, datas[i])) for layout, i in newest.values()]
        if others:  # the message index stands in for the log time
            batches = decode_joint_states([datas[i] for i in reversed(others)], np.array(others[::-1], np.int64))
            rows += [(int(b.log_ns[-1]), b.names, int(b.header_ns[-1]), b.positions[-1]) for b in batches]
        for _, names, stamp_ns, positions in sorted(rows, key=lambda row: row[0]):
            for name, value in zip(names, positions.tolist(), strict=True):
                if np.isfinite(value):
                    self.values[name] = value
            self.stamp_ns = stamp_ns

    def q(self, robot: Robot) -> FloatArray:
        """``(robot.num_dofs,)``: the robot's zero configuration with every joint known here filled in (the joint
        mapping replay uses, :meth:`~apollo_blender_core.model.robot.Robot.q_from_joint_positions`)."""
        return robot.q_from_joint_positions(list(self.values), list(self.values.values()))


class RobotBuilder:
    """Builds the robot of a description in a background thread: its meshes collected like a recording's
    attachments (``package_paths``, then the ament index), its URDD through the replay cache."""

    def __init__(self, package_paths: Mapping[str, Path] | None = None, *, cache_root: Path | None = None,
                 log: Callable[[str], None] = print) -> None:
        self.package_paths = dict(package_paths or {})
        self.cache_root = cache_root
        self.log = log
        self.version = 0
        self.source: RobotSource | None = None
        self._xml: str | None = None
        self._result: tuple[str, RobotSource | None] | None = None
        self._thread: threading.Thread | None = None
        self._pending: str | None = None

    def submit(self, xml: str) -> None:
        """Build ``xml`` unless it is the description already built or being built."""
        if xml == self._xml or xml == self._pending:
            return
        self._pending = xml
        if self._thread is None or not self._thread.is_alive():
            self._start()

    def _start(self) -> None:
        xml, self._pending = self._pending, None
        assert xml is not None
        self._xml = xml
        self._thread = threading.Thread(target=self._build, args=(xml,), name="live-robot", daemon=True)
        self._thread.start()

    def _build(self, xml: str) -> None:
        started = time.monotonic()
        assets: dict[str, bytes] = {}
        problems: list[str] = []
        try:
            AssetCollector(self.package_paths).collect(xml, assets.__setitem__)
            found = robots_for_replay(RobotDescriptions([(0, xml)], assets),
                                      package_paths=self.package_paths, cache_root=self.cache_root,
                                      problems=problems)
        except ApolloBlenderError as exc:
            problems.append(f"robot_description could not be used: {exc}")
            found = []
        for problem in problems:
            self.log(f"warning: {problem}")
        source = found[0] if found else None
        if source is not None:
            self.log(f"robot {source.robot.name!r}: {source.robot.num_dofs} dofs, {len(assets)} mesh files, "
                     f"built in {time.monotonic() - started:.2f} s")
        self._result = (xml, source)

    def poll(self) -> bool:
        """Take a finished build; True when a new robot (or None, for an unusable description) replaced the old."""
        result, self._result = self._result, None
        if self._pending is not None and (self._thread is None or not self._thread.is_alive()):
            self._start()
        if result is None or result[0] != self._xml:
            return False
        self.source = result[1]
        self.version += 1
        return True

    def wait(self, timeout_s: float) -> None:
        """Wait for the build in progress (tests, and the headless command before it saves)."""
        if self._thread is not None:
            self._thread.join(timeout_s)


class Mirror:
    """Raw messages in, :class:`LiveFrame` out.

    Args:
        builder: builds the robots of the descriptions received.
        fixed_frame: the scene's frame (None: the root of the TF tree holding the robot, else its root link).
        display_options: how displays look, decay and are thinned (as for replay).
    """

    def __init__(self, builder: RobotBuilder, *, fixed_frame: str | None = None,
                 display_options: DisplayOptions | None = None) -> None:
        self.builder = builder
        self.requested_fixed_frame = fixed_frame.lstrip("/") if fixed_frame else None
        self.joints = JointMirror()
        self.tf = NewestTF()
        self.markers = MarkerMirror(package_paths=builder.package_paths, log=builder.log)
        self.displays = DisplayMirror(display_options, report=builder.log)
        self._taken = 0

    def feed(self, role: str, topic: str, datas: Sequence[bytes], *, now_ns: int, msgtype: str = "") -> None:
        """Apply the messages of one topic (of type ``msgtype``) taken in this step, oldest first."""
        if not datas:
            return
        self._taken += len(datas)
        if role == "joint_states":
            self.joints.feed(datas)
        elif role in ("tf", "tf_static"):
            self.tf.feed(datas)
        elif role in ("markers", "marker_arrays"):
            self.markers.feed(topic, datas, is_array=role == "marker_arrays", now_ns=now_ns, lookup=self.tf.lookup,
                              fixed_frame=self.fixed_frame)
        elif role in ("displays", "heavy_displays"):
            self.displays.feed(topic, msgtype, datas, now_ns=now_ns)
        elif role == "robot_description":
            try:
                self.builder.submit(decode_string_cdr(datas[-1]))
            except ValueError as exc:
                self.builder.log(f"warning: robot_description could not be decoded: {exc}")

    @property
    def fixed_frame(self) -> str:
        if self.requested_fixed_frame:
            return self.requested_fixed_frame
        source = self.builder.source
        if source is None:
            return self.tf.root(next(iter(self.tf.edges))) if self.tf.edges else ""
        return self.tf.root(str(source.robot.root_link))

    def frame(self, now_ns: int | None = None, camera: PictureCamera | None = None) -> LiveFrame:
        """The frame of everything fed so far (and what changed since the last frame); display sizes in pixels are
        measured from ``camera``, the view's (None: one fitted to the displays shown)."""
        now = time.time_ns() if now_ns is None else now_ns
        self.builder.poll()
        source = self.builder.source
        fixed = self.fixed_frame
        self.markers.update(now, self.tf.lookup, fixed)
        changed, removed = self.markers.take_changes()
        self.displays.update(now, self.tf.lookup, fixed, None if source is None else source.robot, camera)
        changed_displays, removed_displays = self.displays.take_changes()
        q = None if source is None else self.joints.q(source.robot)
        T_root = np.eye(4)
        if source is not None:
            found = self.tf.lookup(fixed, str(source.robot.root_link))
            T_root = np.eye(4) if found is None else found
        taken, self._taken = self._taken, 0
        return LiveFrame(source, self.builder.version, q, T_root, fixed, self.joints.stamp_ns, self.joints.messages,
                         self.markers.markers, changed, removed, self.markers.newest_stamp_ns, self.displays.tracks,
                         changed_displays, removed_displays, taken, time.time_ns())
