"""The markers a live view shows now, from raw Marker / MarkerArray messages (pure: numpy, no rclpy).

RViz's rules, applied as messages arrive, are replay's (:mod:`apollo_blender_core.planning.markers.actions`):
ADD/MODIFY replaces the marker ``(topic, ns, id)`` and restarts its lifetime, DELETE removes it, DELETEALL removes
the topic's markers (only those of ``ns`` when it is set), and a row with an unknown action or type is skipped. A
marker
is placed in the fixed frame with the newest transform when it arrives; a ``frame_locked`` one follows its frame
at every step, and one whose frame TF does not know yet is placed as soon as it does.

Each marker's geometry and look are what replay plans for it (:mod:`apollo_blender_core.planning.markers`: the
same :func:`~apollo_blender_core.planning.markers.shapes.expand_marker`, kinds, scale and colour rules), so the
Blender side builds it with replay's builders and a live scene looks like the replay of its recording.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.model.transforms import pose_matrices
from apollo_blender_core.planning.markers.actions import (
    FOREVER_NS,
    MarkerActions,
    deleteall_reaches,
    lifetime_ends,
    marker_actions,
)
from apollo_blender_core.planning.markers.model import (
    DEFAULT_MAX_POINTS,
    KIND_OF_TYPE,
    Kind,
    MarkerGeometries,
    MarkerGeometry,
    TrackIdentity,
    mesh_resource_file,
)
from apollo_blender_core.planning.markers.shapes import Reporter, expand_marker, finite_geometries, geometry_key
from apollo_blender_core.session.decode.marker_events import Marker, MarkerBlock
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder

FloatArray = NDArray[np.float64]
MarkerKey = tuple[str, str, int]  # topic, ns, id
#: A marker's drawn fields: (its numbers as bytes, frame id, text, mesh resource).
Source = tuple[bytes, str, str, str] | tuple[()]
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
    expires_ns: int = FOREVER_NS  # when its lifetime ends
    source: Source = ()  # what the message said (see :func:`row_sources`), to spot a marker re-sent unchanged


def row_sources(block: MarkerBlock) -> list[Source]:
    """Every field of each marker of ``block`` that shapes what is drawn, one tuple per row (built for the whole
    block at once: comparing them is how an unchanged marker is told apart without decoding it)."""
    k = len(block)
    if not k:
        return []
    columns: list[NDArray[Any]] = [block.types, block.frame_locked, block.embedded, block.pose, block.color,
                                   block.point_counts(), block.color_counts()]
    listed = [rows for rows in (block.points, block.colors) if not isinstance(rows, np.ndarray)]
    columns += [rows for rows in (block.points, block.colors) if isinstance(rows, np.ndarray)]
    table = np.concatenate([np.ascontiguousarray(c).reshape(k, -1).view(np.uint8) for c in columns], axis=1)
    width, data = table.shape[1], table.tobytes()
    fixed = [data[i * width:(i + 1) * width] for i in range(k)]
    if listed:  # points or colours of varying counts: their bytes row by row
        fixed = [b"".join((row, *(np.asarray(rows[i]).tobytes() for rows in listed))) for i, row in enumerate(fixed)]
    return list(zip(fixed, block.frame_ids, block.texts, block.mesh_resources, strict=True))


def newest_rows(blocks: Sequence[MarkerBlock], actions: Sequence[MarkerActions]
                ) -> list[tuple[MarkerBlock, MarkerActions, Sequence[int]]]:
    """The rows of ``blocks`` (one step's messages of a topic, oldest first, each with its :class:`MarkerActions`)
    that decide what is shown: all of them in order, or, when every row is a new version, only the newest version
    of each marker (latest wins)."""
    if len(blocks) < 2 or not all(a.all_versions for a in actions):
        return [(block, a, range(len(block))) for block, a in zip(blocks, actions, strict=True)]
    seen: set[tuple[str, int]] = set()
    chosen: list[tuple[MarkerBlock, MarkerActions, Sequence[int]]] = []
    for block, a in zip(reversed(blocks), reversed(actions), strict=True):
        rows: list[int] = []
        for i, key in reversed(list(enumerate(zip(block.ns, block.ids.tolist(), strict=True)))):
            if key not in seen:
                seen.add(key)
                rows.append(i)
        chosen.append((block, a, rows[::-1]))
    return chosen[::-1]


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
        package_paths: ``{pkg: folder}`` for MESH_RESOURCE ``package://`` URIs (then the ament index), resolved as
            replay resolves them; a mesh marker's geometry then names the local file.
        log: called once with a ``warning: ...`` line per MESH_RESOURCE URI that names no file here (such a
            marker is not drawn, as in RViz).
    """

    def __init__(self, *, max_points: int = DEFAULT_MAX_POINTS, package_paths: Mapping[str, Path] | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.markers: dict[MarkerKey, LiveMarker] = {}
        self.package_paths = dict(package_paths or {})
        self.log = log
        self._resource_files: dict[str, Path | None] = {}  # MESH_RESOURCE URI -> local file (None: found nowhere)
        self.max_points = max_points
        self.report = Reporter()
        self.newest_stamp_ns = 0
        self._changed: set[MarkerKey] = set()
        self._removed: set[MarkerKey] = set()
        self._unsettled: set[MarkerKey] = set()  # to place at every update: not placed yet, or frame-locked
        self._next_expiry_ns = FOREVER_NS  # no lifetime ends before this
        self._decoders: dict[str, MarkerDecoder] = {}

    def feed(self, topic: str, datas: Sequence[bytes], *, is_array: bool, now_ns: int, lookup: Lookup,
             fixed_frame: str) -> None:
        """Apply raw messages of ``topic`` in arrival order."""
        problems: list[str] = []
        decoder = self._decoders.get(topic)
        if decoder is None:  # one per topic: it remembers the layout of the array its publisher repeats
            decoder = self._decoders[topic] = MarkerDecoder(topic, is_array=is_array, problems=problems)
        decoder.problems = problems
        blocks = [block for _, block in decoder.decode(datas, range(len(datas))) if len(block)]
        actions = [marker_actions(topic, block, self.report) for block in blocks]
        for block, block_actions, rows in newest_rows(blocks, actions):
            self._apply_rows(topic, block, block_actions, rows, now_ns)
        if blocks:
            self.newest_stamp_ns = max(self.newest_stamp_ns, *(int(block.stamps_ns.max()) for block in blocks))
        for problem in problems:
            self.report.once(problem, problem)
        self.update(now_ns, lookup, fixed_frame, only=self._changed)

    def _apply_rows(self, topic: str, block: MarkerBlock, actions: MarkerActions, rows: Sequence[int],
                    now_ns: int) -> None:
        """Apply ``rows`` of ``block`` in order; a marker re-sent as it was only restarts its lifetime."""
        sources = row_sources(block)
        ns, ids = block.ns, block.ids.tolist()
        versions, deletes, deletealls = (a.tolist() for a in (actions.versions, actions.deletes, actions.deletealls))
        ends = lifetime_ends(now_ns, block.lifetime_ns).tolist()
        placed: tuple[FloatArray, NDArray[np.float32]] | None = None
        for i in rows:
            key = (topic, ns[i], ids[i])
            if deletes[i]:
                self._remove(key)
            elif deletealls[i]:
                keys = [k for k in self.markers if k[0] == topic]
                for k, reached in zip(keys, deleteall_reaches(ns[i], [k[1] for k in keys]).tolist(), strict=True):
                    if reached:
                        self._remove(k)
            elif versions[i]:
                known = self.markers.get(key)
                if known is not None and known.source == sources[i]:
                    known.expires_ns = self._expires(ends[i])
                    continue
                if placed is None:  # poses and colours of the whole message at once, once one marker needs them
                    placed = pose_matrices(block.pose[:, :3], block.pose[:, 3:7]), srgb_to_linear(block.color)
                self._apply(topic, key, block.row(i), ends[i], block.pose[i], placed[0][i], placed[1][i], sources[i])
            # any other row is skipped (marker_actions reported it)

    def _apply(self, topic: str, key: MarkerKey, m: Marker, expires_ns: int, pose_row: FloatArray, pose: FloatArray,
               color: NDArray[np.float32], source: Source) -> None:
        """A new version of marker ``key`` (an ADD of a known type); one with nothing to draw removes it."""
        marker_type, frame_id = int(m.type), str(m.frame_id).lstrip("/")
        kind = KIND_OF_TYPE[marker_type]
        geometry = marker_geometry(m, topic, self.report, self.max_points)
        if geometry is not None and geometry.mesh_resource:
            geometry = self._with_local_file(geometry, topic)
        if geometry is None:
            self._remove(key)
            return
        self.markers[key] = LiveMarker(
            key, marker_type, kind, geometry, geometry_key(geometry, marker_type),
            _WHITE if geometry.colors is not None else color, np.array(pose_row[7:10], dtype=np.float64), frame_id,
            bool(m.frame_locked), pose, pose, False, self._expires(expires_ns), source)
        self._removed.discard(key)
        self._changed.add(key)
        self._unsettled.add(key)

    def _with_local_file(self, geometry: MarkerGeometry, topic: str) -> MarkerGeometry | None:
        """``geometry`` naming the local file of its MESH_RESOURCE URI; None (warned once) when there is none."""
        uri = geometry.mesh_resource
        if uri not in self._resource_files:
            path = mesh_resource_file(uri, self.package_paths)
            self._resource_files[uri] = path if path is not None and path.is_file() else None
            if self._resource_files[uri] is None:
                message = (f"MESH_RESOURCE {uri!r} on {topic} names no file here; pass --package-path pkg=dir (the "
                           "panel's Package paths) or install the package. Not drawn")
                self.report.once(f"resource:{uri}", message)
                if self.log is not None:
                    self.log(f"warning: {message}")
        path = self._resource_files[uri]
        return None if path is None else replace(geometry, mesh_resource=str(path))

    def _remove(self, key: MarkerKey) -> None:
        if self.markers.pop(key, None) is not None:
            self._removed.add(key)
        self._changed.discard(key)
        self._unsettled.discard(key)

    def _expires(self, expires_ns: int) -> int:
        self._next_expiry_ns = min(self._next_expiry_ns, expires_ns)
        return expires_ns

    def update(self, now_ns: int, lookup: Lookup, fixed_frame: str, *, only: set[MarkerKey] | None = None) -> None:
        """Expire markers past their lifetime and place those that need it (``only``: just these, new ones)."""
        if now_ns >= self._next_expiry_ns:  # only when the earliest lifetime may have ended
            for key in [k for k, m in self.markers.items() if m.expires_ns <= now_ns]:
                self._remove(key)
            self._next_expiry_ns = min((m.expires_ns for m in self.markers.values()), default=FOREVER_NS)
        for key in list(self._unsettled if only is None else only):
            marker = self.markers.get(key)
            if marker is None:
                continue
            T = np.eye(4) if marker.frame_id in ("", fixed_frame) else lookup(fixed_frame, marker.frame_id)
            if T is None:
                marker.placed = False
                continue
            matrix = T @ marker.pose
            if not marker.placed or not np.array_equal(matrix, marker.matrix):
                self._changed.add(key)
            marker.matrix, marker.placed = matrix, True
            if not marker.frame_locked:
                self._unsettled.discard(key)

    def take_changes(self) -> tuple[list[MarkerKey], list[MarkerKey]]:
        """(markers added, changed or moved; markers removed) since the last call."""
        changed = sorted(k for k in self._changed if k in self.markers)
        removed = sorted(self._removed)
        self._changed, self._removed = set(), set()
        return changed, removed
