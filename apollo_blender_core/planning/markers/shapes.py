"""One marker message into its primitive geometry (pure): RViz's rules per type, thinning, non-finite points, and
the arrow mesh."""

from __future__ import annotations

import hashlib

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.planning.markers.model import (
    ARROW,
    CUBE,
    CUBE_LIST,
    CYLINDER,
    LINE_LIST,
    LINE_STRIP,
    MESH_RESOURCE,
    POINTS,
    SPHERE,
    SPHERE_LIST,
    TEXT_VIEW_FACING,
    TRIANGLE_LIST,
    TYPE_NAMES,
    FloatArray,
    MarkerGeometries,
    MarkerGeometry,
    TrackIdentity,
    strip_edges,
)
from apollo_blender_core.session.decode.marker_events import MarkerLike


class Reporter:
    """Collects problems, each distinct message once."""

    def __init__(self) -> None:
        self.messages: list[str] = []
        self._seen: set[str] = set()

    def once(self, key: str, message: str) -> None:
        if key not in self._seen:
            self._seen.add(key)
            self.messages.append(message)


_TYPE_BYTES = {t: t.to_bytes(2, "little") for t in TYPE_NAMES}


def geometry_key(g: MarkerGeometry, marker_type: int) -> bytes:
    """Content hash of a geometry; edges and faces follow from the type and the point count."""
    parts = [_TYPE_BYTES[marker_type], g.points.tobytes()]
    if g.colors is not None:
        parts += [b"c", g.colors.tobytes()]
    if g.text or g.mesh_resource:
        parts.append(g.text.encode() + b"\0" + g.mesh_resource.encode() + bytes([g.mesh_use_embedded_materials]))
    return hashlib.blake2b(b"".join(parts), digest_size=16).digest()



def finite_geometries(table: MarkerGeometries, report: Reporter, track: TrackIdentity) -> MarkerGeometries:
    """Geometries with non-finite points fixed (checked once per track, in bulk): such points are dropped, and
    lines/triangles that used them too."""
    if np.isfinite(table.points).all():
        return table
    fixed: list[MarkerGeometry] = []
    dropped = 0
    for g in table:
        finite = np.isfinite(g.points).all(axis=1)
        if finite.all():
            fixed.append(g)
            continue
        dropped += int((~finite).sum())
        remap = np.cumsum(finite) - 1
        edges = None if g.edges is None else remap[g.edges[finite[g.edges].all(axis=1)]].astype(np.int32)
        faces = None if g.faces is None else remap[g.faces[finite[g.faces].all(axis=1)]].astype(np.int32)
        fixed.append(MarkerGeometry(points=g.points[finite], edges=edges, faces=faces,
                                    colors=None if g.colors is None else g.colors[finite], text=g.text,
                                    mesh_resource=g.mesh_resource,
                                    mesh_use_embedded_materials=g.mesh_use_embedded_materials))
    report.once(f"nan:{track.topic}:{track.ns}:{track.marker_id}",
                f"marker {track.ns!r}/{track.marker_id} on {track.topic}: {dropped} non-finite points dropped")
    return MarkerGeometries.from_list(fixed)


# ----------------------------------------------------------------------------------------------------------------
# expanding one marker into its primitive geometry


def _points_and_colors(m: MarkerLike, report: Reporter, topic: str, max_points: int
                       ) -> tuple[FloatArray, NDArray[np.float32] | None]:
    points = m.points
    if not (isinstance(points, np.ndarray) and points.dtype == np.float64 and points.ndim == 2):
        points = np.asarray(points if points is not None else _NO_POINTS, dtype=np.float64).reshape(-1, 3)
    if m.colors is None or np.size(m.colors) == 0:  # the common case, cheaply; finiteness is checked per track
        return points, None
    colors_in = np.asarray(m.colors if m.colors is not None else np.zeros((0, 4)), dtype=np.float64).reshape(-1, 4)
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        report.once(f"nan:{topic}:{m.ns}:{m.id}",
                    f"marker {m.ns!r}/{m.id} on {topic}: {int((~finite).sum())} non-finite points dropped")
    colors: NDArray[np.float32] | None = None
    if colors_in.shape[0] == points.shape[0] and points.shape[0] > 0:
        base_alpha = float(np.asarray(m.color, dtype=np.float64).reshape(4)[3])
        colors = srgb_to_linear(colors_in)
        colors[:, 3] *= base_alpha  # RViz: alpha = color.a x colors[i].a
        colors = colors[finite]
    elif colors_in.shape[0] not in (0, points.shape[0]):
        report.once(f"colors:{topic}:{m.ns}:{m.id}",
                    f"marker {m.ns!r}/{m.id} on {topic}: {colors_in.shape[0]} colors for {points.shape[0]} points; "
                    "using the marker colour")
    points = points[finite]
    return points, colors


def _thin(m: MarkerLike, points: FloatArray, colors: NDArray[np.float32] | None, group: int, report: Reporter,
          topic: str, max_points: int) -> tuple[FloatArray, NDArray[np.float32] | None]:
    """Keep at most ``max_points`` points (whole groups of ``group`` points: pairs, triangles)."""
    if points.shape[0] <= max_points:
        return points, colors
    n_groups = points.shape[0] // group
    stride = int(np.ceil(points.shape[0] / max_points))
    keep = (np.arange(0, n_groups, stride)[:, None] * group + np.arange(group)[None, :]).reshape(-1)
    report.once(f"big:{topic}:{m.ns}:{m.id}",
                f"marker {m.ns!r}/{m.id} on {topic} ({TYPE_NAMES[int(m.type)]}) has {points.shape[0]} points, "
                f"more than {max_points}: drawing every {stride}th {'point' if group == 1 else 'element'}")
    return points[keep], None if colors is None else colors[keep]


_NO_POINTS = np.zeros((0, 3))
_ORIGIN = np.zeros((1, 3))
_ORIGIN.setflags(write=False)


def expand_marker(m: MarkerLike, report: Reporter, topic: str, max_points: int) -> MarkerGeometry | None:
    """The geometry of one marker message, in its pose frame; None (reported) when nothing can be drawn."""
    marker_type = int(m.type)
    origin = _ORIGIN
    if marker_type in (CUBE, SPHERE, CYLINDER):
        return MarkerGeometry(points=origin)
    if marker_type in (CUBE_LIST, SPHERE_LIST, POINTS):
        points, colors = _points_and_colors(m, report, topic, max_points)
        points, colors = _thin(m, points, colors, 1, report, topic, max_points)
        return MarkerGeometry(points=points, colors=colors)
    if marker_type == LINE_STRIP:
        points, colors = _points_and_colors(m, report, topic, max_points)
        points, colors = _thin(m, points, colors, 1, report, topic, max_points)
        return MarkerGeometry(points=points, edges=strip_edges(points.shape[0]), colors=colors)
    if marker_type == LINE_LIST:
        points, colors = _points_and_colors(m, report, topic, max_points)
        if points.shape[0] % 2:
            report.once(f"odd:{topic}:{m.ns}:{m.id}",
                        f"LINE_LIST {m.ns!r}/{m.id} on {topic} has an odd number of points; the last is ignored")
            points, colors = points[:-1], None if colors is None else colors[:-1]
        points, colors = _thin(m, points, colors, 2, report, topic, max_points)
        edges = np.arange(points.shape[0], dtype=np.int32).reshape(-1, 2)
        return MarkerGeometry(points=points, edges=edges, colors=colors)
    if marker_type == TRIANGLE_LIST:
        points, colors = _points_and_colors(m, report, topic, max_points)
        if points.shape[0] % 3:
            report.once(f"tri:{topic}:{m.ns}:{m.id}",
                        f"TRIANGLE_LIST {m.ns!r}/{m.id} on {topic} has {points.shape[0]} points, not a multiple of "
                        "3; the incomplete triangle is ignored")
            keep = points.shape[0] - points.shape[0] % 3
            points, colors = points[:keep], None if colors is None else colors[:keep]
        points, colors = _thin(m, points, colors, 3, report, topic, max_points)
        faces = np.arange(points.shape[0], dtype=np.int32).reshape(-1, 3)
        return MarkerGeometry(points=points * np.asarray(m.scale, dtype=np.float64).reshape(3), faces=faces,
                              colors=colors)
    if marker_type == ARROW:
        return _arrow(m, np.asarray(m.scale, dtype=np.float64).reshape(3), report, topic)
    if marker_type == TEXT_VIEW_FACING:
        return MarkerGeometry(points=origin, text=str(m.text))
    if marker_type == MESH_RESOURCE:
        if not str(m.mesh_resource):
            report.once(f"mesh:{topic}:{m.ns}:{m.id}",
                        f"MESH_RESOURCE {m.ns!r}/{m.id} on {topic} has an empty mesh_resource; skipped")
            return None
        return MarkerGeometry(points=origin, mesh_resource=str(m.mesh_resource),
                              mesh_use_embedded_materials=bool(getattr(m, "mesh_use_embedded_materials", False)))
    return None


ARROW_SEGMENTS = 16
ARROW_HEAD_FRACTION = 0.23  # RViz: the head is 23 % of a pose arrow's length


def arrow_mesh(start: ArrayLike, end: ArrayLike, shaft_diameter: float, head_diameter: float, head_length: float
               ) -> tuple[FloatArray, NDArray[np.int32]]:
    """A closed arrow mesh from ``start`` to ``end`` (3,): vertices (n, 3) metres, faces (k, 3)."""
    p0 = np.asarray(start, dtype=np.float64).reshape(3)
    p1 = np.asarray(end, dtype=np.float64).reshape(3)
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    x = axis / length
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(x, helper)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    head_length = min(max(head_length, 0.0), length)
    shaft_length = length - head_length
    angles = np.linspace(0.0, 2 * np.pi, ARROW_SEGMENTS, endpoint=False)
    ring = np.cos(angles)[:, None] * y + np.sin(angles)[:, None] * z  # (s, 3) unit circle around the axis
    r_shaft, r_head = shaft_diameter / 2.0, head_diameter / 2.0
    s = ARROW_SEGMENTS
    vertices = np.concatenate([
        p0 + r_shaft * ring,                          # 0..s-1     shaft bottom ring
        p0 + shaft_length * x + r_shaft * ring,       # s..2s-1    shaft top ring
        p0 + shaft_length * x + r_head * ring,        # 2s..3s-1   head base ring
        [p0, p0 + shaft_length * x, p1],              # 3s, 3s+1, 3s+2: bottom centre, head base centre, tip
    ])
    i = np.arange(s)
    j = (i + 1) % s
    bottom, head_centre, tip = 3 * s, 3 * s + 1, 3 * s + 2
    faces = np.concatenate([
        np.stack([np.full(s, bottom), j, i], axis=1),                 # bottom cap
        np.stack([i, j, s + j], axis=1), np.stack([i, s + j, s + i], axis=1),  # shaft side
        np.stack([np.full(s, head_centre), 2 * s + i, 2 * s + j], axis=1)[:, [0, 2, 1]],  # head base (facing back)
        np.stack([2 * s + i, 2 * s + j, np.full(s, tip)], axis=1),    # cone
    ]).astype(np.int32)
    return vertices, faces


def _arrow(m: MarkerLike, scale: FloatArray, report: Reporter, topic: str) -> MarkerGeometry | None:
    points = np.asarray(m.points if m.points is not None else np.zeros((0, 3)), dtype=np.float64).reshape(-1, 3)
    if points.shape[0] == 2:
        # two points: scale.x shaft diameter, scale.y head diameter, scale.z head length (0: RViz's default share)
        length = float(np.linalg.norm(points[1] - points[0]))
        head_length = float(scale[2]) if scale[2] > 0 else ARROW_HEAD_FRACTION * length
        vertices, faces = arrow_mesh(points[0], points[1], float(scale[0]), float(scale[1]), head_length)
    elif points.shape[0] == 0:
        # from the pose: scale.x length, scale.y/z width/height of the head; the shaft is half as thick
        unit_v, faces = arrow_mesh((0, 0, 0), (1, 0, 0), 0.5, 1.0, ARROW_HEAD_FRACTION)
        vertices = unit_v * scale
    else:
        report.once(f"arrow:{topic}:{m.ns}:{m.id}",
                    f"ARROW {m.ns!r}/{m.id} on {topic} has {points.shape[0]} points (needs 0 or 2); skipped")
        return None
    if vertices.shape[0] == 0 or not np.isfinite(vertices).all():
        return None
    return MarkerGeometry(points=vertices, faces=faces)

