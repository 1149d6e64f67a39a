"""The marker timeline's data model (pure): RViz marker constants, what the planner reads and what it gives the
Blender layer (:class:`MarkerTrack` with its :class:`MarkerGeometries` table), and mesh-resource and edge helpers."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, overload

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.urdf import resolve_mesh_uri
from apollo_blender_core.session.decode.marker_events import MarkerLike

# visualization_msgs/Marker type and action values
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, CUBE_LIST, SPHERE_LIST, POINTS = range(9)
TEXT_VIEW_FACING, MESH_RESOURCE, TRIANGLE_LIST = 9, 10, 11
ADD, MODIFY_DEPRECATED, DELETE, DELETEALL = 0, 1, 2, 3

TYPE_NAMES = {
    ARROW: "ARROW", CUBE: "CUBE", SPHERE: "SPHERE", CYLINDER: "CYLINDER", LINE_STRIP: "LINE_STRIP",
    LINE_LIST: "LINE_LIST", CUBE_LIST: "CUBE_LIST", SPHERE_LIST: "SPHERE_LIST", POINTS: "POINTS",
    TEXT_VIEW_FACING: "TEXT_VIEW_FACING", MESH_RESOURCE: "MESH_RESOURCE", TRIANGLE_LIST: "TRIANGLE_LIST",
}

Kind = Literal["cubes", "spheres", "cylinders", "lines", "triangles", "text", "mesh"]
KIND_OF_TYPE: dict[int, Kind] = {
    ARROW: "triangles", CUBE: "cubes", SPHERE: "spheres", CYLINDER: "cylinders", LINE_STRIP: "lines",
    LINE_LIST: "lines", CUBE_LIST: "cubes", SPHERE_LIST: "spheres", POINTS: "cubes", TEXT_VIEW_FACING: "text",
    MESH_RESOURCE: "mesh", TRIANGLE_LIST: "triangles",
}

DEFAULT_MAX_POINTS = 200_000
FloatArray = NDArray[np.float64]


class MarkerEventLike(Protocol):
    """A marker with the log time and topic it arrived on (``apollo_blender_core.session.MarkerEvent``)."""

    @property
    def log_time_ns(self) -> int: ...
    @property
    def topic(self) -> str: ...
    @property
    def marker(self) -> MarkerLike: ...


# lookup_many(target_frame, source_frame, stamps_ns (T,)) -> (T, 4, 4) T_target_source, NaN or None where unknown
TransformLookup = Callable[[str, str, NDArray[np.int64]], "FloatArray | None"]


def mesh_resource_file(uri: str, package_paths: Mapping[str, Path]) -> Path | None:
    """The local file a MESH_RESOURCE ``uri`` names (replay and the live view both resolve with it).

    ``package://pkg/rest``: ``package_paths[pkg] / rest``, else the package found through the ament index
    (``AMENT_PREFIX_PATH``, ``ROS_PACKAGE_PATH``); a ``file://`` URI or a plain path as written. None for other
    schemes and packages found nowhere. The file may not exist (the Blender layer reports it).
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].lstrip("/").partition("/")
        if package in package_paths:
            return Path(package_paths[package]) / rest
        return resolve_mesh_uri(uri)
    if uri.startswith("file://"):
        return Path(uri[len("file://"):])
    return Path(uri) if "://" not in uri else None


_STRIP_EDGES: dict[int, NDArray[np.int32]] = {}


def strip_edges(n: int) -> NDArray[np.int32]:
    """(n - 1, 2) edges of a polyline of n points (shared, read-only: strips of one length are common)."""
    edges = _STRIP_EDGES.get(n)
    if edges is None:
        i = np.arange(max(n - 1, 0), dtype=np.int32)
        edges = np.stack([i, i + 1], axis=1)
        edges.setflags(write=False)
        if len(_STRIP_EDGES) < 4096:
            _STRIP_EDGES[n] = edges
    return edges


@dataclass(slots=True)
class MarkerGeometry:
    """One distinct geometry of a track, in the marker's pose frame (metres).

    ``points`` (n, 3); ``edges`` (m, 2) int32 for lines; ``faces`` (k, 3) int32 for triangles; ``colors`` (n, 4)
    float32 linear RGBA per point, or None when the whole version has the track's per-frame colour.
    """

    points: NDArray[np.floating[Any]]
    edges: NDArray[np.int32] | None = None
    faces: NDArray[np.int32] | None = None
    colors: NDArray[np.float32] | None = None
    text: str = ""
    mesh_resource: str = ""
    mesh_use_embedded_materials: bool = False



class MarkerGeometries(Sequence[MarkerGeometry]):
    """The distinct geometries of one track (G of them) as flat arrays, which the Blender layer turns into one mesh
    without a Python object per geometry; indexing gives a :class:`MarkerGeometry` viewing them.

    ``points`` (N, 3) float32 (what Blender stores; the marker pose stays float64) with ``point_offsets`` (G + 1,);
    ``strips`` (G,) marks line strips, whose edges follow from their point count and are not stored; the other
    geometries' ``edges`` (E, 2) / ``faces`` (K, 3) int32 hold indices local to their geometry, with
    ``edge_offsets`` / ``face_offsets`` (G + 1,); ``colors`` (N, 4) float32 linear RGBA or None when no geometry
    has per-point colours, ``has_colors`` (G,) which do; ``texts``, ``mesh_resources`` and ``embedded`` per
    geometry (text and mesh kinds).
    """

    def __init__(self, points: NDArray[np.float32], point_offsets: NDArray[np.int64], *,
                 edges: NDArray[np.int32] | None = None, edge_offsets: NDArray[np.int64] | None = None,
                 faces: NDArray[np.int32] | None = None, face_offsets: NDArray[np.int64] | None = None,
                 colors: NDArray[np.float32] | None = None, has_colors: NDArray[np.bool_] | None = None,
                 texts: list[str] | None = None, mesh_resources: list[str] | None = None,
                 embedded: list[bool] | None = None, strips: NDArray[np.bool_] | None = None) -> None:
        g = len(point_offsets) - 1
        none = np.zeros(g + 1, np.int64)
        self.points = points
        self.point_offsets = point_offsets
        self.edges = edges if edges is not None else np.zeros((0, 2), np.int32)
        self.edge_offsets = edge_offsets if edge_offsets is not None else none
        self.faces = faces if faces is not None else np.zeros((0, 3), np.int32)
        self.face_offsets = face_offsets if face_offsets is not None else none
        self.colors = colors
        self.has_colors = has_colors if has_colors is not None else np.zeros(g, bool)
        self.strips = strips if strips is not None else np.zeros(g, bool)
        self.texts = texts if texts is not None else [""] * g
        self.mesh_resources = mesh_resources if mesh_resources is not None else [""] * g
        self.embedded = embedded if embedded is not None else [False] * g

    @classmethod
    def from_list(cls, geometries: Sequence[MarkerGeometry]) -> MarkerGeometries:
        """The table of a list of geometries."""
        if isinstance(geometries, MarkerGeometries):
            return geometries
        def offsets(sizes: list[int]) -> NDArray[np.int64]:
            return np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]).astype(np.int64)
        points = [np.asarray(g.points, np.float32).reshape(-1, 3) for g in geometries]
        edges = [np.zeros((0, 2), np.int32) if g.edges is None else np.asarray(g.edges, np.int32).reshape(-1, 2)
                 for g in geometries]
        faces = [np.zeros((0, 3), np.int32) if g.faces is None else np.asarray(g.faces, np.int32).reshape(-1, 3)
                 for g in geometries]
        has_colors = np.array([g.colors is not None for g in geometries], bool)
        colors = None
        if has_colors.any():
            colors = np.concatenate([np.ones((len(p), 4), np.float32) if g.colors is None
                                     else np.asarray(g.colors, np.float32).reshape(-1, 4)
                                     for g, p in zip(geometries, points, strict=True)])
        return cls(np.concatenate(points) if points else np.zeros((0, 3), np.float32),
                   offsets([len(p) for p in points]),
                   edges=np.concatenate(edges) if edges else None, edge_offsets=offsets([len(e) for e in edges]),
                   faces=np.concatenate(faces) if faces else None, face_offsets=offsets([len(f) for f in faces]),
                   colors=colors, has_colors=has_colors, texts=[g.text for g in geometries],
                   mesh_resources=[g.mesh_resource for g in geometries],
                   embedded=[g.mesh_use_embedded_materials for g in geometries])

    def __len__(self) -> int:
        return len(self.point_offsets) - 1

    @overload
    def __getitem__(self, index: int) -> MarkerGeometry: ...

    @overload
    def __getitem__(self, index: slice) -> list[MarkerGeometry]: ...

    def __getitem__(self, index: int | slice) -> MarkerGeometry | list[MarkerGeometry]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        g = int(index) + len(self) if index < 0 else int(index)
        if not 0 <= g < len(self):
            raise IndexError(f"geometry {index} of {len(self)}")
        a, b = int(self.point_offsets[g]), int(self.point_offsets[g + 1])
        ea, eb = int(self.edge_offsets[g]), int(self.edge_offsets[g + 1])
        fa, fb = int(self.face_offsets[g]), int(self.face_offsets[g + 1])
        edges = strip_edges(b - a) if self.strips[g] else self.edges[ea:eb]
        return MarkerGeometry(
            points=self.points[a:b], edges=edges if len(edges) else None,
            faces=self.faces[fa:fb] if fb > fa else None,
            colors=self.colors[a:b] if self.colors is not None and self.has_colors[g] else None,
            text=self.texts[g], mesh_resource=self.mesh_resources[g], mesh_use_embedded_materials=self.embedded[g])

    def vertex_geometry(self) -> NDArray[np.int32]:
        """(N,) the geometry index of every point."""
        return np.repeat(np.arange(len(self), dtype=np.int32), np.diff(self.point_offsets))

    def mesh_edges(self) -> NDArray[np.int32]:
        """(E, 2) edges indexing :attr:`points`: every strip's polyline, then the stored edges shifted by their
        geometry's first point."""
        counts = np.diff(self.point_offsets)
        if counts.size and not len(self.edges) and self.strips.all() and (counts == counts[0]).all() and counts[0]:
            # strips of one length (the usual line strips): edge k of each strip from a broadcast, no repeat
            grid: NDArray[np.int32] = np.empty((counts.size, int(counts[0]) - 1, 2), np.int32)
            np.add(self.point_offsets[:-1, None].astype(np.int32), np.arange(grid.shape[1], dtype=np.int32),
                   out=grid[:, :, 0])
            np.add(grid[:, :, 0], 1, out=grid[:, :, 1])
            return grid.reshape(-1, 2)
        shift = np.repeat(self.point_offsets[:-1], np.diff(self.edge_offsets))
        lengths = np.maximum(np.diff(self.point_offsets)[self.strips] - 1, 0)
        n = int(lengths.sum())
        edges: NDArray[np.int32] = np.empty((n + len(self.edges), 2), np.int32)
        # strip edge k starts at point k + (its strip's first point - the strip's first edge), written in place
        first = (self.point_offsets[:-1][self.strips] - (np.cumsum(lengths) - lengths)).astype(np.int32)
        np.add(np.repeat(first, lengths), np.arange(n, dtype=np.int32), out=edges[:n, 0])
        np.add(edges[:n, 0], 1, out=edges[:n, 1])
        edges[n:] = self.edges + shift[:, None]
        return edges

    def mesh_faces(self) -> NDArray[np.int32]:
        """(K, 3) triangles indexing :attr:`points`."""
        shift = np.repeat(self.point_offsets[:-1], np.diff(self.face_offsets))
        faces: NDArray[np.int32] = (self.faces + shift[:, None]).astype(np.int32)
        return faces


@dataclass
class TrackIdentity:
    """Whose primitives a track holds: one marker identity (topic, ns, id) and one primitive kind."""

    topic: str
    ns: str
    marker_id: int
    kind: Kind


@dataclass
class MarkerTrack:
    """One marker identity's primitives of one kind, sampled on the replay frames (F = number of frames).

    ``geometries`` the distinct geometries (a list of :class:`MarkerGeometry` is turned into the table);
    ``geometry_index`` (F,) int32 indexes them (-1: not alive at that frame). The pose, scale and colour are held
    once per distinct value (L rows) and indexed per frame by ``look_index`` (F,) (-1: not alive): ``look_pose``
    (L, 4, 4) the marker pose in the fixed frame, ``look_scale`` (L, 3) the marker scale, ``look_color`` (L, 4)
    float32 linear RGBA (white where per-point colours hold the colour). :attr:`T_fixed_marker`, :attr:`scale`
    and :attr:`color` give them per frame.
    """

    topic: str
    ns: str
    marker_id: int
    kind: Kind
    collection_name: str
    geometries: MarkerGeometries
    geometry_index: NDArray[np.int32]
    look_index: NDArray[np.int32]
    look_pose: FloatArray
    look_scale: FloatArray
    look_color: NDArray[np.float32]

    def __post_init__(self) -> None:
        if not isinstance(self.geometries, MarkerGeometries):  # a list of MarkerGeometry
            self.geometries = MarkerGeometries.from_list(self.geometries)

    @property
    def alive(self) -> NDArray[np.bool_]:
        """(F,) True where the marker is alive."""
        return self.geometry_index >= 0

    def _per_frame(self, values: NDArray[Any], dead: NDArray[Any]) -> NDArray[Any]:
        out: NDArray[Any] = np.empty((self.look_index.size, *values.shape[1:]), values.dtype)
        out[:] = dead
        alive = self.look_index >= 0
        out[alive] = values[self.look_index[alive]]
        return out

    @property
    def T_fixed_marker(self) -> FloatArray:
        """(F, 4, 4) the marker pose in the fixed frame at every frame (identity where not alive)."""
        return self._per_frame(self.look_pose, np.eye(4))

    @property
    def scale(self) -> FloatArray:
        """(F, 3) the marker scale at every frame (zero where not alive)."""
        return self._per_frame(self.look_scale, np.zeros(3))

    @property
    def color(self) -> NDArray[np.float32]:
        """(F, 4) float32 linear RGBA at every frame (zero where not alive)."""
        return self._per_frame(self.look_color, np.zeros(4, np.float32))

    def visible_spans(self) -> NDArray[np.int64]:
        """(k, 2) ``[first, last]`` frame indices (inclusive, 0-based) of every run of frames where it is alive."""
        return runs_of_true(self.alive)


@dataclass
class MarkerTimeline:
    """Every marker track of a replay, plus what went wrong (each problem reported once)."""

    frame_stamps_ns: NDArray[np.int64]
    fixed_frame: str
    tracks: list[MarkerTrack] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    num_events: int = 0

    def identities(self) -> dict[str, list[MarkerTrack]]:
        """Tracks grouped by collection name (one collection per marker identity)."""
        grouped: dict[str, list[MarkerTrack]] = {}
        for track in self.tracks:
            grouped.setdefault(track.collection_name, []).append(track)
        return grouped

    def track(self, ns: str, marker_id: int, *, topic: str | None = None, kind: Kind | None = None) -> MarkerTrack:
        """The track of one identity; raises ReplayError naming the ones that exist when there is none."""
        for t in self.tracks:
            same = t.ns == ns and t.marker_id == marker_id and (topic is None or t.topic == topic)
            if same and (kind is None or t.kind == kind):
                return t
        known = ", ".join(sorted({f"{t.topic}:{t.ns}/{t.marker_id}" for t in self.tracks})) or "none"
        raise ReplayError(f"no marker track {ns!r}/{marker_id} (topic {topic}); known: {known}")


def runs_of_true(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """(k, 2) inclusive ``[first, last]`` index pairs of the runs of True in a 1-D boolean array."""
    m = np.asarray(mask, dtype=bool).astype(np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    spans: NDArray[np.int64] = np.stack([starts, ends], axis=1).astype(np.int64)
    return spans



