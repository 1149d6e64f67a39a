"""The markers a live view shows now, from raw Marker / MarkerArray messages (pure: numpy, no rclpy).

RViz's rules, applied as messages arrive: ADD/MODIFY replaces the marker ``(topic, ns, id)`` and restarts its
lifetime, DELETE removes it, DELETEALL removes the topic's markers (only those of ``ns`` when it is set). A marker
is placed in the fixed frame with the newest transform when it arrives; a ``frame_locked`` one follows its frame
at every step, and one whose frame TF does not know yet is placed as soon as it does.

Each marker's geometry and look are what replay plans for it (:mod:`apollo_blender_core.planning.markers`: the
same :func:`~apollo_blender_core.planning.markers.shapes.expand_marker`, kinds, scale and colour rules), so the
Blender side builds it with replay's builders and a live scene looks like the replay of its recording.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.planning.markers.model import (
    ADD,
    DEFAULT_MAX_POINTS,
    DELETE,
    DELETEALL,
    KIND_OF_TYPE,
    MODIFY_DEPRECATED,
    Kind,
    MarkerGeometries,
    MarkerGeometry,
    TrackIdentity,
    pose_matrices,
    srgb_to_linear,
)
from apollo_blender_core.planning.markers.shapes import Reporter, expand_marker, finite_geometries, geometry_key
from apollo_blender_core.session.decode.markers import Marker
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder

FloatArray = NDArray[np.float64]
MarkerKey = tuple[str, str, int]  # topic, ns, id
#: ``lookup(target, source)`` -> ``T_target_source`` (4, 4) with the newest transforms, or None when unknown.
Lookup = Callable[[str, str], "FloatArray | None"]
_WHITE = np.ones(4, np.float32)


@dataclass
class LiveMarker:
    """The newest version of one marker, as replay plans a version of it.

    ``kind`` is replay's primitive kind (``cubes``, ``spheres``, ``cylinders``, ``lines``, ``triangles``, ``text``,
    ``mesh``) and ``geometry`` its :class:`MarkerGeometry` in the marker's pose frame; ``geometry_key`` a content
    hash of it (the view re-meshes only when it changes). ``matrix`` is ``T_fixed_marker`` (4, 4) without scale,
    ``scale`` (3,) the marker's scale, ``color`` linear RGBA (4,) float32 (white where per-point colours hold it).
    """

    key: MarkerKey
    type: int
    kind: Kind
    geometry: MarkerGeometry
    geometry_key: bytes
    color: NDArray[np.float32]
    scale: FloatArray
    frame_id: str
    frame_locked: bool
    pose: FloatArray  # in frame_id
    matrix: FloatArray
    placed: bool  # whether TF knew frame_id when matrix was computed
    expires_ns: int = 0  # 0: never
    source: bytes = b""  # what the message said (see :func:`_source_key`), to spot a marker re-sent unchanged


def _source_key(m: Marker, pose_row: FloatArray, color: NDArray[np.float32]) -> bytes:
    """Every field of a marker message that shapes what is drawn, as one byte string."""
    head = f"{m.type}|{m.frame_id}|{m.frame_locked}|{m.text}|{m.mesh_resource}|".encode()
    return b"".join((head, pose_row.tobytes(), color.tobytes(), np.asarray(m.points).tobytes(),
                     np.asarray(m.colors).tobytes()))


def marker_geometry(m: Marker, topic: str, report: Reporter, max_points: int) -> MarkerGeometry | None:
    """The geometry replay plans for marker ``m`` (non-finite points dropped, as replay does per track)."""
    geometry = expand_marker(m, report, topic, max_points)
    if geometry is None or np.isfinite(geometry.points).all():
        return geometry
    identity = TrackIdentity(topic, str(m.ns), int(m.id), KIND_OF_TYPE[int(m.type)])
    return finite_geometries(MarkerGeometries.from_list([geometry]), report, identity)[0]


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
        kind = KIND_OF_TYPE.get(marker_type)
        geometry = None if kind is None else marker_geometry(m, topic, self.report, self.max_points)
        if kind is None or geometry is None:
            if kind is None:
                self.report.once(f"type:{topic}:{marker_type}", f"marker type {marker_type} on {topic} is unknown; "
                                 "skipped")
            self._remove(key)
            return
        self.markers[key] = LiveMarker(
            key, marker_type, kind, geometry, geometry_key(geometry, marker_type),
            _WHITE if geometry.colors is not None else color, np.array(pose_row[7:10], dtype=np.float64), frame_id,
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
