"""The world displays a live view shows now (point clouds, scans, maps, paths, poses, odometry, cameras), from raw
messages (pure: numpy, no rclpy).

Each display topic keeps its newest message (latest wins), or, with a decay (``DisplayOptions.decay_s``), the
messages of the last ``decay_s`` seconds (at most :data:`MAX_HISTORY`), and odometry the last ``odometry_keep``
messages, as RViz's trail. When a topic's kept messages change they are planned with replay's own display planner
(:data:`~apollo_blender_core.planning.displays.DISPLAY_PLANNERS`) on a single frame, "now", numbered
:data:`SHOWN_FROM`: so the planned elements are the ones replay would show at that moment, each with a frame span
that covers every Blender frame, and the Blender side shows them with replay's appliers. Messages are placed with
the newest transforms when they arrive, as live markers are. Sizes in pixels of the picture (points, lines,
arrows) are measured as replay measures them, from the view's camera when the Blender side gives one (and again
when it moves), else from a camera fitted to what is shown.

Colour-mapped clouds and scans keep one colour range per topic, so that a colour means the same value from message
to message as in replay: the first planned message's range (its percentiles, or ``color_range`` when given), only
ever widened by later messages' ranges.

Every message kept is decoded and checked with replay's display rule
(:func:`~apollo_blender_core.session.decode.display_decoders.decode_shown`): one that does not decode or cannot be shown
is skipped and counted (:attr:`DisplayMirror.skipped`), and one warning per topic names it with the first reason.
Each track's ``counts`` say, as replay's do, how many messages the topic has received so far, how many of them were
skipped (``skipped_invalid``) and how many are shown now (``kept``).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ApolloBlenderError, RenderError
from apollo_blender_core.planning.displays import DISPLAY_PLANNERS, DisplayMessages, DisplayOptions, DisplayTrack
from apollo_blender_core.planning.displays.model import DisplayContext, count_read
from apollo_blender_core.planning.framing import box_corners
from apollo_blender_core.planning.picture import PictureCamera, plan_picture_camera
from apollo_blender_core.planning.scene_camera import measured_tracks, sizing_boxes
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.display_decoders import decode_shown
from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE
from apollo_blender_core.session.display_reading import skipped_line

#: A view camera that moved less than this share of its distance (and turned less than this many radians) keeps
#: the display sizes measured from it.
CAMERA_STEADY = 0.02


def camera_moved(before: PictureCamera | None, now: PictureCamera | None) -> bool:
    """Whether display sizes measured from camera ``before`` need measuring again from ``now``."""
    if before is None or now is None:
        return (before is None) != (now is None)
    if (before.resolution, before.lens_mm, before.sensor_mm) != (now.resolution, now.lens_mm, now.sensor_mm):
        return True
    a, b = before.placement, now.placement
    reach = max(a.distance, 1e-3)
    return bool(np.linalg.norm(np.subtract(a.location, b.location)) > CAMERA_STEADY * reach
                or np.abs(np.subtract(a.rotation, b.rotation)).max() > CAMERA_STEADY)


#: The Blender frame number of "now": the smallest int attribute value, so spans start before any frame.
SHOWN_FROM = -(2**31)
#: Most messages one topic keeps for a decay or an odometry trail.
MAX_HISTORY = 100
#: ``lookup(target, source)`` -> ``T_target_source`` (4, 4) with the newest transforms, or None when unknown.
Lookup = Callable[[str, str], "NDArray[np.float64] | None"]


class DisplayMirror:
    """The current display of every display topic: :meth:`feed` decodes what will be kept, :meth:`update` expires
    decayed messages and plans the topics that changed.

    Args:
        options: looks, decimation and decay, as for replay (default :class:`DisplayOptions`).
        report: called once with each distinct problem.
    """

    def __init__(self, options: DisplayOptions | None = None, *, report: Callable[[str], None] | None = None
                 ) -> None:
        self.options = options or DisplayOptions()
        self.tracks: dict[str, DisplayTrack] = {}
        self.skipped: dict[str, int] = {}
        """Topic -> messages skipped so far (they do not decode or cannot be shown)."""
        self._received: dict[str, int] = {}
        self._checked: dict[str, int] = {}
        self._first_reason: dict[str, tuple[str, str]] = {}  # topic -> (msgtype, reason)
        self._report = report
        self._reported: set[str] = set()
        self._kept: dict[str, tuple[str, deque[tuple[int, Any]]]] = {}  # topic -> (msgtype, (log_ns, message))
        self._dirty: set[str] = set()
        self._changed: set[str] = set()
        self._removed: set[str] = set()
        self._color_ranges: dict[str, tuple[str, float, float]] = {}  # topic -> (field, low, high) held so far
        self._planned: dict[str, DisplayTrack] = {}  # topic -> its track before its pixel sizes are measured
        self._camera: PictureCamera | None = None

    def _history(self, topic: str, msgtype: str) -> int:
        options = self.options.for_topic(topic)
        if msgtype == ODOMETRY_TYPE:
            return min(options.odometry_keep or MAX_HISTORY, MAX_HISTORY)
        return MAX_HISTORY if options.decay_s > 0 else 1

    def feed(self, topic: str, msgtype: str, datas: Sequence[bytes], *, now_ns: int) -> None:
        """Take the raw messages of ``topic`` received in this step, oldest first (only those kept are decoded)."""
        if msgtype not in DISPLAY_PLANNERS:
            self._once(f"type:{topic}", f"display {topic}: no live display for {msgtype}")
            return
        kept = self._kept.get(topic)
        if kept is None:
            kept = self._kept[topic] = (msgtype, deque(maxlen=self._history(topic, msgtype)))
        history = kept[1]
        self._received[topic] = self._received.get(topic, 0) + len(datas)
        for data in datas[-(history.maxlen or 1):]:
            self._checked[topic] = self._checked.get(topic, 0) + 1
            try:
                checked = decode_shown(msgtype, data)
            except MalformedMessageError as exc:
                self.skipped[topic] = self.skipped.get(topic, 0) + 1
                self._first_reason.setdefault(topic, (msgtype, str(exc)))
                self._once(f"skipped:{topic}", f"display {topic}: a {msgtype} message is skipped, not shown ({exc}); "
                           "later ones that cannot be shown are skipped and counted without a word")
                continue
            if checked.note:
                self._once(f"note:{topic}", f"display {topic}: {checked.note}")
            history.append((now_ns, checked.message))
        self._dirty.add(topic)

    def update(self, now_ns: int, lookup: Lookup, fixed_frame: str, robot: Any = None,
               camera: PictureCamera | None = None) -> None:
        """Drop decayed messages and plan every topic whose kept messages changed, at ``now_ns``; sizes in pixels
        are measured from ``camera`` (the view's; None: a camera fitted to what is shown), and every topic is
        measured anew when the camera has moved."""
        for topic, (_, history) in self._kept.items():
            decay_s = self.options.for_topic(topic).decay_s
            decay_ns = 0 if math.isinf(decay_s) else round(decay_s * 1e9)  # decay "all": the last MAX_HISTORY stay
            while decay_ns > 0 and history and history[0][0] + decay_ns <= now_ns:
                history.popleft()
                self._dirty.add(topic)
        moved = camera_moved(self._camera, camera)
        self._camera = camera
        if not self._dirty and not moved:
            return
        topics = {topic: DisplayMessages(topic, msgtype, np.array([t for t, _ in history], np.int64),
                                         [m for _, m in history], received=self._received.get(topic, 0),
                                         checked=self._checked.get(topic, 0), skipped=self.skipped.get(topic, 0),
                                         skip_reason=self._first_reason.get(topic, ("", ""))[1])
                  for topic, (msgtype, history) in self._kept.items()}

        def lookup_many(target: str, source: str, stamps_ns: NDArray[np.int64]) -> NDArray[np.float64] | None:
            T = lookup(target, source)
            return None if T is None else np.repeat(T[None], len(stamps_ns), axis=0)

        context = DisplayContext(np.array([now_ns], np.int64), np.array([SHOWN_FROM], np.int64), fixed_frame,
                                 lookup_many, 0, self.options, topics, robot)
        planned: set[str] = set()
        for topic in sorted(self._dirty):
            messages = topics[topic]
            if not len(messages.messages):
                self._planned.pop(topic, None)
                if self.tracks.pop(topic, None) is not None:
                    self._removed.add(topic)
                    self._changed.discard(topic)
                continue
            try:
                track = self._plan(topic, messages, context)
            except ApolloBlenderError as exc:
                self._once(f"plan:{topic}", f"display {topic} cannot be shown: {exc}")
                continue
            for problem in track.problems:
                self._once(problem, problem)
            self._planned[topic] = track
            planned.add(topic)
        self._dirty.clear()
        self._measure(sorted(self._planned) if moved else sorted(planned), context, camera)

    def _measure(self, names: Sequence[str], context: DisplayContext, camera: PictureCamera | None) -> None:
        """Show the planned tracks of ``names`` with their pixel sizes measured from ``camera`` (or from a camera
        fitted to every planned topic), as replay measures them."""
        if not names:
            return
        boxes = sizing_boxes(list(self._planned.values()), np.array([SHOWN_FROM], np.int64))
        tracks = [self._planned[name] for name in names]
        if boxes:
            every = np.stack(list(boxes.values()))
            union = np.stack([every[:, 0].min(axis=0), every[:, 1].max(axis=0)])
            picture = camera
            if picture is None:
                try:
                    picture = plan_picture_camera(box_corners(every).reshape(-1, 3))
                except RenderError:
                    picture = None
            if picture is not None:
                def replan(topics: Sequence[str], options: DisplayOptions) -> list[DisplayTrack]:
                    again = dataclasses.replace(context, options=options)
                    return [DISPLAY_PLANNERS[context.topics[t].msgtype](context.topics[t], again) for t in topics]

                tracks = measured_tracks(tracks, self.options, picture, boxes, union, replan)
        for planned in tracks:
            track = dataclasses.replace(planned, counts=dataclasses.replace(planned.counts))  # _planned stays as is
            count_read(track.counts, context.topics[track.topic])
            self.tracks[track.topic] = track
            self._changed.add(track.topic)
            self._removed.discard(track.topic)

    def _plan(self, topic: str, messages: DisplayMessages, context: DisplayContext) -> DisplayTrack:
        """Plan ``topic`` with its colour range held (see the module docstring): planned with the range held so
        far, and again, wider, only when this step's values reach beyond it."""
        plan = DISPLAY_PLANNERS[messages.msgtype]
        if self.options.for_topic(topic).color_range is not None:
            return plan(messages, context)
        held = self._color_ranges.get(topic)
        track = plan(messages, context if held is None else self._with_range(topic, context, held[1:]))
        scales = getattr(track.geometry, "color_scales", ())
        if not scales or not np.isfinite([scales[0].data_low, scales[0].data_high]).all():
            return track
        scale = scales[0]
        low, high = scale.data_low, scale.data_high
        if held is not None and held[0] == scale.field:
            low, high = min(low, held[1]), max(high, held[2])
        self._color_ranges[topic] = (scale.field, low, high)
        if held is None or (scale.field, low, high) == held or not high > low:
            return track
        return plan(messages, self._with_range(topic, context, (low, high)))

    def _with_range(self, topic: str, context: DisplayContext, color_range: tuple[float, float]) -> DisplayContext:
        if not color_range[1] > color_range[0]:
            return context
        overrides = {**self.options.topic_overrides,
                     topic: {**self.options.topic_overrides.get(topic, {}), "color_range": tuple(color_range)}}
        return dataclasses.replace(context, options=dataclasses.replace(self.options, topic_overrides=overrides))

    def skipped_lines(self) -> list[str]:
        """One line per topic that skipped messages: how many of those checked, and the first reason (what
        replay's summary says of a topic)."""
        return [skipped_line(topic, msgtype, self.skipped[topic], self._checked[topic], reason)
                for topic, (msgtype, reason) in sorted(self._first_reason.items())]

    def take_changes(self) -> tuple[list[str], list[str]]:
        """(topics planned anew, topics no longer shown) since the last call."""
        changed, removed = sorted(self._changed), sorted(self._removed)
        self._changed, self._removed = set(), set()
        return changed, removed

    def _once(self, key: str, message: str) -> None:
        if key not in self._reported:
            self._reported.add(key)
            if self._report is not None:
                self._report(f"warning: {message}")
