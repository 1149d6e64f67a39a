"""The markers a live view shows now, from raw Marker / MarkerArray messages (pure: numpy, no rclpy).

RViz's rules, applied as messages arrive: ADD/MODIFY replaces the marker ``(topic, ns, id)`` and restarts its
lifetime, DELETE removes it, DELETEALL removes the topic's markers (only those of ``ns`` when it is set). A marker
is placed in the fixed frame with the newest transform when it arrives; a ``frame_locked`` one follows its frame
at every step, and one whose frame TF does not know yet is placed as soon as it does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.planning.markers.model import (
    ADD,
    CUBE,
    CYLINDER,
    DEFAULT_MAX_POINTS,
    DELETE,
    DELETEALL,
    MODIFY_DEPRECATED,
    SPHERE,
    MarkerGeometry,
    pose_matrices,
    srgb_to_linear,
)
from apollo_blender_core.planning.markers.shapes import Reporter, expand_marker
from apollo_blender_core.session.decode.markers import Marker
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder

FloatArray = NDArray[np.float64]
MarkerKey = tuple[str, str, int]  # topic, ns, id
#: Marker types drawn as one unit mesh of the Blender side, and the per-axis scale that maps it to RViz's size
#: (cube edge 1; sphere and cylinder radius 1, cylinder height 1).
UNIT_SHAPES = {CUBE: ("cube", (1.0, 1.0, 1.0)), SPHERE: ("sphere", (0.5, 0.5, 0.5)),
               CYLINDER: ("cylinder", (0.5, 0.5, 1.0))}
#: ``lookup(target, source)`` -> ``T_target_source`` (4, 4) with the newest transforms, or None when unknown.
Lookup = Callable[[str, str], "FloatArray | None"]


@dataclass
class LiveMarker:
    """One marker as the Blender side draws it.

    ``shape`` names a unit mesh (``cube``, ``sphere``, ``cylinder``) or is None: then ``geometry`` holds the mesh
    (points with edges or faces, in the marker's pose frame; text and mesh resources only a point). ``matrix`` is
    ``T_fixed_marker`` (4, 4), with the unit shape's per-axis scale; ``color`` linear RGBA (4,) float32.
    """

    key: MarkerKey
    type: int
    shape: str | None
    geometry: MarkerGeometry | None
    color: NDArray[np.float32]
    frame_id: str
    frame_locked: bool
    pose: FloatArray  # in frame_id, scale included
    matrix: FloatArray
    placed: bool  # whether TF knew frame_id when matrix was computed
    expires_ns: int = 0  # 0: never
    source: bytes = b""  # what the message said (see :func:`_source_key`), to spot a marker re-sent unchanged


def _source_key(m: Marker, pose_row: FloatArray, color: NDArray[np.float32]) -> bytes:
    """Every field of a marker message that shapes what is drawn, as one byte string."""
    head = f"{m.type}|{m.frame_id}|{m.frame_locked}|{m.text}|{m.mesh_resource}|".encode()
    return b"".join((head, pose_row.tobytes(), color.tobytes(), np.asarray(m.points).tobytes(),
                     np.asarray(m.colors).tobytes()))


class MarkerMirror:
    """The current markers of every topic; :meth:`feed` applies messages, :meth:`update` places and expires.

    Args:
        max_points: markers with more points are thinned (as in replay).
    """

    def __init__(self, *, max_points: int = DEFAULT_MAX_POINTS) -> None:
        self.markers: dict[MarkerKey, LiveMarker] = {}
        self.max_points = max_points
        self.report = Reporter()
        self.newest_stamp_ns = 0
        self._changed: set[MarkerKey] = set()
        self._removed: set[MarkerKey] = set()
        self._decoders: dict[str, MarkerDecoder] = {}

    def feed(self, topic: str, datas: Sequence[bytes], *, is_array: bool, now_ns: int, lookup: Lookup,
             fixed_frame: str) -> None:
        """Apply raw messages of ``topic`` in arrival order."""
        problems: list[str] = []
        decoder = self._decoders.get(topic)
        if decoder is None:  # one per topic: it remembers the layout of the array its publisher repeats
            decoder = self._decoders[topic] = MarkerDecoder(topic, is_array=is_array, problems=problems)
        decoder.problems = problems
        for _, block in decoder.decode(datas, range(len(datas))):
            if not len(block):
                continue
            # poses, scales and colours of the whole message at once; the rest marker by marker
            poses = pose_matrices(block.pose[:, :3], block.pose[:, 3:7])
            colors = srgb_to_linear(block.color)
            for i in range(len(block)):
                self._apply(topic, block.row(i), now_ns, block.pose[i], poses[i], colors[i])
            self.newest_stamp_ns = max(self.newest_stamp_ns, int(block.stamps_ns.max()))
        for problem in problems:
            self.report.once(problem, problem)
        self.update(now_ns, lookup, fixed_frame, only=self._changed)

    def _apply(self, topic: str, m: Marker, now_ns: int, pose_row: FloatArray, pose: FloatArray,
               color: NDArray[np.float32]) -> None:
        action = int(m.action)
        ns, ident = str(m.ns), int(m.id)
        if action == DELETEALL:
            for key in [k for k in self.markers if k[0] == topic and (not ns or k[1] == ns)]:
                self._remove(key)
            return
        key = (topic, ns, ident)
        if action == DELETE:
            self._remove(key)
            return
        if action not in (ADD, MODIFY_DEPRECATED):
            self.report.once(f"action:{topic}:{action}", f"marker action {action} on {topic} is unknown; ignored")
            return
        marker_type, frame_id, lifetime = int(m.type), str(m.frame_id).lstrip("/"), int(m.lifetime_ns)
        expires = now_ns + lifetime if lifetime > 0 else 0
        known = self.markers.get(key)
        source = _source_key(m, pose_row, color)
        if known is not None and known.source == source:
            known.expires_ns = expires  # re-sent as it was: only its lifetime restarts
            return
        geometry = expand_marker(m, self.report, topic, self.max_points)
        if geometry is None:
            self._remove(key)
            return
        shape, unit = UNIT_SHAPES.get(marker_type, (None, (1.0, 1.0, 1.0)))
        if shape is not None:
            pose = pose.copy()
            pose[:3, :3] *= pose_row[7:10] * np.asarray(unit)
        self.markers[key] = LiveMarker(
            key, marker_type, shape, None if shape is not None else geometry, color, frame_id,
            bool(m.frame_locked), pose, pose, False, expires, source)
        self._removed.discard(key)
        self._changed.add(key)

    def _remove(self, key: MarkerKey) -> None:
        if self.markers.pop(key, None) is not None:
            self._removed.add(key)
        self._changed.discard(key)

    def update(self, now_ns: int, lookup: Lookup, fixed_frame: str, *, only: set[MarkerKey] | None = None) -> None:
        """Expire markers past their lifetime and place those that need it (``only``: just these, new ones)."""
        for key in [k for k, m in self.markers.items() if m.expires_ns and m.expires_ns <= now_ns]:
            self._remove(key)
        keys = self.markers if only is None else [k for k in only if k in self.markers]
        for key in list(keys):
            marker = self.markers[key]
            if only is None and marker.placed and not marker.frame_locked:
                continue
            T = np.eye(4) if marker.frame_id in ("", fixed_frame) else lookup(fixed_frame, marker.frame_id)
            if T is None:
                marker.placed = False
                continue
            matrix = T @ marker.pose
            if not marker.placed or not np.array_equal(matrix, marker.matrix):
                self._changed.add(key)
            marker.matrix, marker.placed = matrix, True

    def take_changes(self) -> tuple[list[MarkerKey], list[MarkerKey]]:
        """(markers added, changed or moved; markers removed) since the last call."""
        changed = sorted(k for k in self._changed if k in self.markers)
        removed = sorted(self._removed)
        self._changed, self._removed = set(), set()
        return changed, removed
