"""What a replay's automatic camera, lights and ground plane are fitted to (pure numpy).

:func:`plan_framing` returns world-space points that enclose everything the replay shows (robot links and alive
markers) on a subsample of its frames (:data:`FRAMING_SAMPLES` at most, evenly spread, first and last included):
the corners of each link's or marker's bounding box, moved by its planned pose. Nothing is loaded into Blender or
evaluated there, so the cost grows with the number of links and markers, not with the session length. Mesh bounds
come from the file's header where it has one (glTF accessors), else from loading the file once.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ApolloBlenderError

FloatArray = NDArray[np.float64]
FRAMING_SAMPLES = 60
TEXT_WIDTH_PER_CHARACTER = 0.6  # of the text height, a generous average advance of Blender's default font
_GLB_MAGIC = b"glTF"
_GLTF_TRANSFORM_KEYS = ("matrix", "translation", "rotation", "scale")
_CORNER_PICK = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
_STL_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


@dataclass(frozen=True)
class Framing:
    """World corners of what the replay shows: ``points (n, 3)`` on the sampled ``frame_numbers`` (what the camera
    fits) and ``start_points (m, 3)`` on the first frame (what the lights and ground fit, as the scene opens)."""

    points: FloatArray
    start_points: FloatArray
    frame_numbers: NDArray[np.int64]


def sample_frame_indices(num_frames: int, count: int = FRAMING_SAMPLES) -> NDArray[np.int64]:
    """Up to ``count`` frame indices spread evenly over ``0 .. num_frames - 1``, both ends included."""
    if num_frames <= 0:
        return np.zeros(0, np.int64)
    indices: NDArray[np.int64] = np.unique(np.round(np.linspace(0, num_frames - 1, min(num_frames, count)))).astype(
        np.int64)
    return indices


def box_corners(bounds: FloatArray) -> FloatArray:
    """The 8 corners ``(..., 8, 3)`` of axis-aligned boxes ``bounds (..., 2, 3)`` (min and max corner)."""
    bounds = np.asarray(bounds, np.float64)
    return np.where(_CORNER_PICK == 0, bounds[..., :1, :], bounds[..., 1:, :])


def _moved(corners: FloatArray, T: FloatArray) -> FloatArray:
    """``corners (..., c, 3)`` moved by ``T (..., 4, 4)`` (the leading axes broadcast)."""
    moved: FloatArray = np.einsum("...ij,...cj->...ci", T[..., :3, :3], corners) + T[..., None, :3, 3]
    return moved


# ----------------------------------------------------------------------------------------------------------------
# mesh files and link geometry


def mesh_file_bounds(path: str | Path) -> FloatArray | None:
    """``(2, 3)`` min and max corner of the vertices of a mesh file (None when it cannot be read or is empty).

    Binary glTF written as one untransformed node per mesh is read from its accessors' ``min``/``max``, binary STL
    straight from its triangles; anything else is loaded with :func:`~apollo_blender_core.model.mesh_files.load_mesh`.
    """
    path = Path(path)
    try:
        bounds = _glb_bounds(path) if path.suffix.lower() == ".glb" else None
        if bounds is None and path.suffix.lower() == ".stl":
            bounds = _binary_stl_bounds(path)
        if bounds is None:
            from apollo_blender_core.model.mesh_files import load_mesh

            mesh = load_mesh(path)
            bounds = None if mesh.n_vertices == 0 else mesh.bounds()
    except Exception:  # an unreadable file frames nothing; spawning it reports the problem
        return None
    return None if bounds is None or not np.all(np.isfinite(bounds)) else np.asarray(bounds, np.float64)


def _glb_bounds(path: Path) -> FloatArray | None:
    with path.open("rb") as stream:
        head = stream.read(20)
        if len(head) < 20 or head[:4] != _GLB_MAGIC:
            return None
        length, kind = struct.unpack("<II", head[12:20])
        if kind != 0x4E4F534A:  # "JSON"
            return None
        document = json.loads(stream.read(length))
    nodes = document.get("nodes", [])
    if any(key in node for node in nodes for key in _GLTF_TRANSFORM_KEYS) or any("children" in n for n in nodes):
        return None
    accessors = document.get("accessors", [])
    corners = []
    for mesh in document.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            accessor = accessors[primitive["attributes"]["POSITION"]]
            if "min" not in accessor or "max" not in accessor:
                return None
            corners.append([accessor["min"], accessor["max"]])
    if not corners:
        return None
    both = np.asarray(corners, np.float64)
    return _min_max(np.concatenate([both[:, 0], both[:, 1]]))


def _binary_stl_bounds(path: Path) -> FloatArray | None:
    data = path.read_bytes()
    if len(data) < 84:
        return None
    count = struct.unpack("<I", data[80:84])[0]
    if count == 0 or len(data) != 84 + count * _STL_RECORD.itemsize:
        return None  # ASCII STL
    return _min_max(np.frombuffer(data, _STL_RECORD, count, 84)["vertices"].reshape(-1, 3))


def geometry_bounds(geometry: Any, bounds_of_file: Callable[[Path], FloatArray | None]) -> FloatArray | None:
    """``(2, 3)`` bounds of a URDF geometry in its own frame (None: a mesh without a readable file)."""
    kind = geometry.kind
    if kind == "mesh":
        if geometry.path is None:
            return None
        bounds = bounds_of_file(Path(geometry.path))
        if bounds is None:
            return None
        return _min_max(bounds * np.asarray(geometry.scale, np.float64))
    half: FloatArray
    if kind == "box":
        half = 0.5 * np.asarray(geometry.size, np.float64)
    elif kind == "sphere":
        half = np.full(3, float(geometry.radius))
    elif kind in ("cylinder", "capsule"):
        r, length = float(geometry.radius), float(geometry.length or 0.0)
        half = np.array([r, r, 0.5 * length + (r if kind == "capsule" else 0.0)])
    else:
        return None
    return _min_max([-half, half])


def _min_max(points: Any) -> FloatArray:
    """``(2, 3)`` min and max corner of ``points (n, 3)``."""
    p = np.asarray(points, np.float64)
    return np.stack([p.min(axis=0), p.max(axis=0)])


def link_bounds(robot: Any, chain: Any | None = None,
                bounds_of_file: Callable[[Path], FloatArray | None] = mesh_file_bounds) -> list[FloatArray | None]:
    """Per link of ``robot`` (in ``link_names`` order): ``(2, 3)`` bounds in the link frame of what a spawned robot
    shows there, or None for a link without geometry. As the spawner does, a link's URDD ``plain`` meshes are used
    when ``chain`` has them, else the link's visuals."""
    urdd = getattr(chain, "urdd", None)
    urdd_robot = getattr(chain, "robot", None)
    out: list[FloatArray | None] = []
    for link in robot.links:
        paths: list[Path] = []
        if urdd is not None and urdd_robot is not None and link.name in urdd_robot.link_names:
            try:
                paths = [Path(p) for p in urdd.mesh_paths("plain", urdd_robot.link_index(link.name))]
            except ApolloBlenderError:  # a URDD without plain meshes: the visuals, as the spawner does
                paths = []
        if paths:
            boxes = [b for b in (bounds_of_file(p) for p in paths) if b is not None]
        else:
            boxes = []
            for visual in link.visuals:
                local = geometry_bounds(visual.geometry, bounds_of_file)
                if local is not None:
                    boxes.append(_min_max(_moved(box_corners(local), np.asarray(visual.origin, np.float64))))
        out.append(_min_max(np.concatenate(boxes)) if boxes else None)
    return out


def robot_points(motion: Any, bounds: Sequence[FloatArray | None], indices: NDArray[np.int64]) -> FloatArray:
    """World corners ``(n, 3)`` of every link box of ``motion`` (a planned robot) on frame ``indices``."""
    having = [b for b in bounds if b is not None]
    links = [i for i, b in enumerate(bounds) if b is not None]
    if not having or len(indices) == 0:
        return np.zeros((0, 3))
    q = np.asarray(motion.q, np.float64)[indices]
    T_root_link = motion.robot.fk(q)[:, links]  # (K, L, 4, 4)
    T = np.asarray(motion.T_fixed_root, np.float64)[indices][:, None] @ T_root_link
    corners = box_corners(np.stack(having))  # (L, 8, 3)
    return _moved(corners[None], T).reshape(-1, 3)


# ----------------------------------------------------------------------------------------------------------------
# markers


def _track_boxes(track: Any, geometry: NDArray[np.int64], scale: FloatArray,
                 bounds_of_file: Callable[[Path], FloatArray | None],
                 resources: Mapping[str, Path]) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Boxes ``(P, 2, 3)`` in the marker frame of a track's geometries ``geometry (P,)`` at ``scale (P, 3)``, and
    ``(P,)`` which of them have any."""
    table = track.geometries
    boxes = np.zeros((len(geometry), 2, 3))
    if track.kind in ("text", "mesh"):  # one object per distinct text or mesh: few
        found = np.ones(len(geometry), bool)
        for row, g in enumerate(geometry):
            if track.kind == "text":
                half = max(0.5, 0.5 * TEXT_WIDTH_PER_CHARACTER * len(table.texts[g])) * abs(float(scale[row, 2]))
                boxes[row] = [[-half] * 3, [half] * 3]  # whatever way it turns, it faces the camera
                continue
            path = resources.get(table.mesh_resources[g])
            bounds = bounds_of_file(Path(path)) if path is not None else None
            if bounds is None:
                found[row] = False
            else:
                boxes[row] = _min_max(bounds * scale[row])
        return boxes, found
    starts, counts = table.point_offsets[geometry], table.point_offsets[geometry + 1] - table.point_offsets[geometry]
    found = counts > 0
    starts, counts = starts[found], counts[found]
    first = np.cumsum(counts) - counts
    points = np.asarray(table.points[np.arange(int(counts.sum())) + np.repeat(starts - first, counts)], np.float64)
    if track.kind in ("cubes", "spheres", "cylinders"):
        pad = 0.5 * np.abs(scale[found])
    elif track.kind == "lines":
        pad = np.repeat(0.5 * np.abs(scale[found, :1]), 3, axis=1)
    else:  # triangles: the points are scaled already
        pad = np.zeros((int(found.sum()), 3))
    boxes[found, 0] = np.minimum.reduceat(points, first, axis=0) - pad
    boxes[found, 1] = np.maximum.reduceat(points, first, axis=0) + pad
    return boxes, found


def marker_points(timeline: Any, indices: NDArray[np.int64], resources: Mapping[str, Path] | None = None,
                  bounds_of_file: Callable[[Path], FloatArray | None] = mesh_file_bounds) -> FloatArray:
    """World corners ``(n, 3)`` of every marker alive on frame ``indices`` (``resources``: mesh URI -> file)."""
    out = []
    for track in timeline.tracks:
        geometry, look = track.geometry_index[indices], track.look_index[indices]
        alive = (geometry >= 0) & (look >= 0)
        if not alive.any():
            continue
        pairs = np.unique(np.stack([geometry[alive], look[alive]], axis=1), axis=0).astype(np.int64)
        boxes, found = _track_boxes(track, pairs[:, 0], np.asarray(track.look_scale, np.float64)[pairs[:, 1]],
                                    bounds_of_file, resources or {})
        poses = np.asarray(track.look_pose, np.float64)[pairs[found, 1]]
        out.append(_moved(box_corners(boxes[found]), poses).reshape(-1, 3))
    return np.concatenate(out) if out else np.zeros((0, 3))


def plan_framing(plan: Any, chains: Sequence[Any | None] = (), resources: Mapping[str, Path] | None = None, *,
                 samples: int = FRAMING_SAMPLES) -> Framing:
    """What to frame over ``plan`` (a :class:`~apollo_blender_core.planning.replay.ReplayPlan`): its robots (with
    the URDD ``chains`` they are spawned from, one per robot or None) and markers, on ``samples`` frames."""
    indices = sample_frame_indices(plan.num_frames, samples)
    cache: dict[Path, FloatArray | None] = {}

    def bounds_of_file(path: Path) -> FloatArray | None:
        if path not in cache:
            cache[path] = mesh_file_bounds(path)
        return cache[path]

    links = [link_bounds(motion.robot, chains[index] if index < len(chains) else None, bounds_of_file)
             for index, motion in enumerate(plan.robots)]

    def corners(at: NDArray[np.int64]) -> FloatArray:
        parts = [robot_points(motion, bounds, at) for motion, bounds in zip(plan.robots, links, strict=True)]
        parts.append(marker_points(plan.markers, at, resources, bounds_of_file))
        points = np.concatenate(parts)
        finite: FloatArray = points[np.all(np.isfinite(points), axis=1)]
        return finite

    return Framing(points=corners(indices), start_points=corners(indices[:1]),
                   frame_numbers=np.asarray(plan.frame_numbers, np.int64)[indices])
