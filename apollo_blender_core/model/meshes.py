"""Mesh loading into numpy: COLLADA (.dae), STL (binary and ASCII), OBJ (+MTL), glTF/GLB and URDF primitives.

Everything comes back as a :class:`MeshData` in metres, with vertex normals and, where the file has any colour
information (materials, vertex colours, textures), linear RGBA vertex colours. Every part of a file is merged into
one mesh with the file's own node transforms applied.

Colour spaces: glTF stores linear colours (its specification says so); COLLADA and OBJ/MTL colours, texture images
and URDF ``<material>`` colours are display (sRGB) colours, as RViz shows them, and are converted to linear here.

COLLADA: ``<unit meter>`` is applied (trimesh reports but does not apply it). ``<up_axis>`` is read and, by default,
treated the way ROS tools treat it (RViz, Gazebo and most assimp-based robotics loaders set
``AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION``): as Z-up geometry whatever the tag says. Real descriptions depend on
this: robotiq_2f_85's collision DAEs are tagged ``Y_UP`` yet their vertices coincide with the ``Z_UP``-tagged
visuals; rotating them by the tag would put them 90 degrees off. ``load_mesh(..., collada_up_axis=True)`` rotates by
the tag as the COLLADA specification reads.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import MeshError

__all__ = [
    "MESH_SUFFIXES",
    "MeshData",
    "crease_shaded",
    "linear_to_srgb",
    "link_collision_mesh",
    "link_visual_mesh",
    "load_mesh",
    "merge_meshes",
    "primitive_mesh",
    "srgb_to_linear",
    "transform_mesh",
]

MESH_SUFFIXES = (".dae", ".stl", ".obj", ".glb", ".gltf", ".ply", ".off")
"""File suffixes :func:`load_mesh` reads (lower case)."""

# Tessellation of URDF primitives: fine enough for a close-up render, small enough for hundreds of links.
CYLINDER_SECTIONS = 48
SPHERE_SUBDIVISIONS = 3
CAPSULE_COUNT = (32, 32)
# Faces meeting at more than this angle get split normals (hard edge) on primitives.
CREASE_ANGLE_RAD = float(np.radians(30.0))

_LINEAR_SUFFIXES = (".glb", ".gltf")
_FLOAT = np.float64


class GeometryLike(Protocol):
    """What :func:`primitive_mesh` needs of a URDF geometry (``apollo_blender_core.model.robot.Geometry``)."""

    @property
    def kind(self) -> str: ...
    @property
    def size(self) -> Any: ...
    @property
    def radius(self) -> float | None: ...
    @property
    def length(self) -> float | None: ...
    @property
    def uri(self) -> str | None: ...
    @property
    def path(self) -> Path | None: ...
    @property
    def scale(self) -> Any: ...


class ElementLike(Protocol):
    """A URDF ``<visual>`` or ``<collision>``: its origin (4x4 ``T_link_geometry``) and geometry."""

    @property
    def origin(self) -> Any: ...
    @property
    def geometry(self) -> GeometryLike: ...


class LinkLike(Protocol):
    @property
    def name(self) -> str: ...
    @property
    def visuals(self) -> Sequence[Any]: ...
    @property
    def collisions(self) -> Sequence[Any]: ...


class RobotLike(Protocol):
    @property
    def link_names(self) -> Sequence[str]: ...
    @property
    def links(self) -> Sequence[Any]: ...


@dataclass(frozen=True, eq=False)
class MeshData:
    """A triangle mesh as numpy arrays.

    Attributes:
        vertices: ``(n, 3)`` float64, metres.
        faces: ``(m, 3)`` int64 vertex indices, counter-clockwise seen from outside.
        normals: ``(n, 3)`` float64 unit vertex normals, or None.
        colors: ``(n, 4)`` float32 linear RGBA per vertex in [0, 1], or None.
        rgba: ``(4,)`` float32 linear RGBA when the whole mesh has one colour, else None.
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    normals: NDArray[np.float64] | None = None
    colors: NDArray[np.float32] | None = None
    rgba: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise MeshError(f"vertices must have shape (n, 3), got {self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise MeshError(f"faces must have shape (m, 3), got {self.faces.shape}")
        n = len(self.vertices)
        if self.normals is not None and self.normals.shape != (n, 3):
            raise MeshError(f"normals must have shape ({n}, 3), got {self.normals.shape}")
        if self.colors is not None and self.colors.shape != (n, 4):
            raise MeshError(f"colors must have shape ({n}, 4), got {self.colors.shape}")

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def is_empty(self) -> bool:
        return self.n_faces == 0

    def bounds(self) -> NDArray[np.float64]:
        """``(2, 3)`` axis-aligned min and max corner, metres; zeros for an empty mesh."""
        if self.n_vertices == 0:
            return np.zeros((2, 3))
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def with_uniform_color(self, rgba: ArrayLike) -> MeshData:
        """A copy coloured ``rgba`` (linear, ``(4,)``) everywhere."""
        color = np.asarray(rgba, dtype=np.float32).reshape(4)
        colors = np.broadcast_to(color, (self.n_vertices, 4)).astype(np.float32)
        return MeshData(self.vertices, self.faces, self.normals, colors, color.copy())

    def to_trimesh(self) -> Any:
        """This mesh as a ``trimesh.Trimesh`` (no processing; colours as uint8 linear)."""
        import trimesh

        kwargs: dict[str, Any] = {}
        if self.normals is not None:
            kwargs["vertex_normals"] = self.normals
        if self.colors is not None:
            kwargs["vertex_colors"] = _to_uint8(self.colors)
        return trimesh.Trimesh(self.vertices, self.faces, process=False, **kwargs)


def srgb_to_linear(rgba: ArrayLike) -> NDArray[np.float32]:
    """sRGB display colours ``(..., 3 or 4)`` in [0, 1] to linear; alpha (4th channel) is left as is."""
    c = np.asarray(rgba, dtype=np.float64)
    out = c.copy()
    rgb = np.clip(c[..., :3], 0.0, 1.0)
    out[..., :3] = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return out.astype(np.float32)


def linear_to_srgb(rgba: ArrayLike) -> NDArray[np.float32]:
    """Inverse of :func:`srgb_to_linear`."""
    c = np.asarray(rgba, dtype=np.float64)
    out = c.copy()
    rgb = np.clip(c[..., :3], 0.0, 1.0)
    out[..., :3] = np.where(rgb <= 0.0031308, rgb * 12.92, 1.055 * rgb ** (1.0 / 2.4) - 0.055)
    return out.astype(np.float32)


def transform_mesh(mesh: MeshData, T: ArrayLike | None = None, scale: ArrayLike = (1.0, 1.0, 1.0)) -> MeshData:
    """Scale per axis, then apply the ``(4, 4)`` transform ``T`` (e.g. ``T_link_geometry``).

    A negative scale (a mirror) would turn the mesh inside out; faces are re-wound so that normals and winding
    still face outward.
    """
    scale_xyz = _as_scale(scale)
    T_mat = np.eye(4) if T is None else np.asarray(T, dtype=_FLOAT)
    if T_mat.shape != (4, 4):
        raise MeshError(f"transform must be a (4, 4) matrix, got shape {T_mat.shape}")
    linear = T_mat[:3, :3] @ np.diag(scale_xyz)
    vertices = mesh.vertices @ linear.T + T_mat[:3, 3]
    faces = mesh.faces
    normals = mesh.normals
    det = float(np.linalg.det(linear))
    if normals is not None:
        if abs(det) > 1e-300:
            normals = normals @ np.linalg.inv(linear)  # inverse transpose, applied to row vectors
            normals = _unit_rows(normals)
        else:
            normals = None
    if det < 0.0:
        faces = faces[:, ::-1].copy()
    if normals is None and len(faces):
        normals = _vertex_normals(vertices, faces)
    return MeshData(vertices, faces, normals, mesh.colors, mesh.rgba)


def merge_meshes(meshes: Sequence[MeshData], *, fill_rgba: ArrayLike | None = None) -> MeshData:
    """One mesh from several. Parts without colours get ``fill_rgba`` (linear) when another part has colours."""
    parts = [m for m in meshes if m.n_vertices]
    if not parts:
        return MeshData(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    if len(parts) == 1:
        return parts[0]
    offsets = np.cumsum([0] + [m.n_vertices for m in parts[:-1]])
    vertices = np.concatenate([m.vertices for m in parts])
    faces = np.concatenate([m.faces + off for m, off in zip(parts, offsets, strict=True)])
    normals = None
    if all(m.normals is not None for m in parts):
        normals = np.concatenate([m.normals for m in parts if m.normals is not None])
    colors = None
    if any(m.colors is not None for m in parts):
        fill = np.asarray(DEFAULT_LINEAR_RGBA if fill_rgba is None else fill_rgba, dtype=np.float32).reshape(4)
        colors = np.concatenate(
            [m.colors if m.colors is not None else np.broadcast_to(fill, (m.n_vertices, 4)) for m in parts]
        ).astype(np.float32)
    if normals is None:
        normals = _vertex_normals(vertices, faces)
    return MeshData(vertices, faces, normals, colors, _uniform_rgba(colors))


def load_mesh(path: str | Path, *, scale: ArrayLike = (1.0, 1.0, 1.0), collada_up_axis: bool = False) -> MeshData:
    """Read a mesh file into one merged :class:`MeshData` (metres, Z up).

    Args:
        path: a .dae, .stl, .obj, .glb/.gltf (or .ply/.off) file.
        scale: ``(3,)`` per-axis scale applied after the file's own units (URDF ``<mesh scale>``); negative values
            mirror and are re-wound so normals face outward.
        collada_up_axis: rotate COLLADA files by their ``<up_axis>`` tag (off by default, as in RViz; see the
            module docstring).

    Raises:
        MeshError: the file is missing, of an unknown type or unreadable.
    """
    file_path = Path(path)
    suffix = file_path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(
            f"unsupported mesh file type {suffix or '(none)'!r}: {file_path}; supported: {', '.join(MESH_SUFFIXES)}"
        )
    if not file_path.is_file():
        raise MeshError(f"mesh file not found: {file_path}; check the URI and the package paths")
    mesh = _load_file(file_path, suffix, collada_up_axis)
    if not np.allclose(_as_scale(scale), 1.0):
        mesh = transform_mesh(mesh, None, scale)
    return mesh


def primitive_mesh(geometry: GeometryLike) -> MeshData:
    """The triangle mesh of a URDF geometry in its own frame (no ``<origin>`` applied).

    Box: edge lengths ``size``; cylinder and capsule: ``radius`` and ``length`` along z, centred (a capsule's
    ``length`` is that of its cylindrical part); sphere: ``radius``; mesh: the file at ``path``, with ``scale``.
    """
    import trimesh

    kind = geometry.kind
    if kind == "mesh":
        if geometry.path is None:
            raise MeshError(f"mesh {geometry.uri!r} was not resolved to a file; pass its package with package_paths")
        return load_mesh(geometry.path, scale=geometry.scale)
    if kind == "box":
        size = np.asarray(geometry.size, dtype=_FLOAT).reshape(-1)
        if size.shape != (3,) or np.any(size < 0):
            raise MeshError(f"box size must be three non-negative lengths, got {geometry.size!r}")
        tm = trimesh.creation.box(extents=size)
    elif kind == "cylinder":
        tm = trimesh.creation.cylinder(
            radius=_positive(geometry.radius, "cylinder radius"),
            height=_positive(geometry.length, "cylinder length"),
            sections=CYLINDER_SECTIONS,
        )
    elif kind == "sphere":
        tm = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=_positive(geometry.radius, "radius"))
    elif kind == "capsule":
        tm = trimesh.creation.capsule(
            height=_nonnegative(geometry.length, "capsule length"),
            radius=_positive(geometry.radius, "capsule radius"),
            count=list(CAPSULE_COUNT),
        )
    else:
        raise MeshError(f"unknown geometry kind {kind!r}; expected mesh, box, cylinder, sphere or capsule")
    return crease_shaded(np.asarray(tm.vertices, dtype=_FLOAT), np.asarray(tm.faces, dtype=np.int64))


def crease_shaded(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    crease_angle_rad: float = CREASE_ANGLE_RAD,
    colors: ArrayLike | None = None,
) -> MeshData:
    """Normals for a mesh whose file has none: smooth across edges flatter than ``crease_angle_rad``, hard beyond.

    Coincident vertices are welded first (STL files are triangle soups), then every vertex is split by the groups of
    faces around it that meet at less than the crease angle, like Blender's "auto smooth". Pure numpy.

    Args:
        vertices: ``(n, 3)`` float, metres.
        faces: ``(m, 3)`` int.
        crease_angle_rad: faces meeting at a larger angle get separate normals.
        colors: optional ``(n, 4)`` per-vertex colours carried over to the split vertices.
    """
    v = np.asarray(vertices, dtype=_FLOAT)
    f = np.asarray(faces, dtype=np.int64)
    rgba = None if colors is None else np.asarray(colors, dtype=np.float32)
    if len(f) == 0:
        return MeshData(v, f, np.tile([0.0, 0.0, 1.0], (len(v), 1)), rgba, _uniform_rgba(rgba))
    # weld: vertices at the same position (to ~1e-9 m) and of the same colour become one
    key = np.round(v / 1e-9).astype(np.int64)
    if rgba is not None:
        key = np.concatenate([key, np.round(rgba * 1000).astype(np.int64)], axis=1)
    _, weld = np.unique(key, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    fw = weld[f]
    tri = v[f]
    area_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    unit_normals = _unit_rows(area_normals)
    # every (face, corner) incidence, grouped by welded vertex; pair it with every other face at that vertex
    inc_vertex = fw.reshape(-1)
    inc_face = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(inc_vertex, kind="stable")
    v_sorted = inc_vertex[order]
    f_sorted = inc_face[order]
    group_size = np.bincount(v_sorted)[v_sorted]
    group_start = np.searchsorted(v_sorted, v_sorted, side="left")
    pair_i = np.repeat(np.arange(len(order)), group_size)
    pair_offset = np.arange(len(pair_i)) - np.repeat(np.cumsum(group_size) - group_size, group_size)
    pair_j = group_start[pair_i] + pair_offset
    fi, fj = f_sorted[pair_i], f_sorted[pair_j]
    smooth = np.einsum("ij,ij->i", unit_normals[fi], unit_normals[fj]) >= np.cos(crease_angle_rad)
    corner_normals_sorted = np.zeros((len(order), 3))
    np.add.at(corner_normals_sorted, pair_i[smooth], area_normals[fj[smooth]])
    corner_normals = np.empty_like(corner_normals_sorted)
    corner_normals[order] = _unit_rows(corner_normals_sorted)
    fallback = np.linalg.norm(corner_normals, axis=1) < 0.5  # degenerate faces: give them their vertex's normal
    corner_normals[fallback] = unit_normals[inc_face[fallback]]
    # one output vertex per distinct (welded vertex, normal)
    corner_key = np.concatenate([inc_vertex[:, None], np.round(corner_normals * 1e6).astype(np.int64)], axis=1)
    _, corner_first, corner_index = np.unique(corner_key, axis=0, return_index=True, return_inverse=True)
    corner_index = corner_index.reshape(-1)
    source_vertex = f.reshape(-1)[corner_first]
    out_colors = None if rgba is None else rgba[source_vertex]
    return MeshData(
        v[source_vertex], corner_index.reshape(-1, 3).astype(np.int64), corner_normals[corner_first], out_colors,
        _uniform_rgba(out_colors),
    )


DEFAULT_LINEAR_RGBA = srgb_to_linear((0.8, 0.8, 0.8, 1.0))
"""Colour given to uncoloured parts merged with coloured ones (RViz's default light grey), linear."""


def link_visual_mesh(robot: RobotLike, link: str | int | LinkLike) -> MeshData | None:
    """All visuals of ``link`` merged in the link frame, or None when it has none that can be loaded.

    A visual's colour is the mesh file's own (materials, vertex colours, textures) when it has one, as in RViz,
    else the URDF ``<material>`` colour; visuals whose mesh file is missing are left out (``robot.missing_meshes``
    lists them).
    """
    link_obj = _find_link(robot, link)
    return _merge_elements(link_obj.visuals, use_material=True)


def link_collision_mesh(robot: RobotLike, link: str | int | LinkLike) -> MeshData | None:
    """All collision geometries of ``link`` merged in the link frame (no colours), or None."""
    link_obj = _find_link(robot, link)
    return _merge_elements(link_obj.collisions, use_material=False)


# --- internals -------------------------------------------------------------------------------------------------


def _merge_elements(elements: Sequence[Any], *, use_material: bool) -> MeshData | None:
    parts: list[MeshData] = []
    for element in elements:
        geometry = element.geometry
        if geometry.kind == "mesh" and (geometry.path is None or not Path(geometry.path).is_file()):
            continue
        mesh = primitive_mesh(geometry)
        if use_material:
            rgba = getattr(element, "rgba", None)
            if mesh.colors is None and rgba is not None:
                mesh = mesh.with_uniform_color(srgb_to_linear(np.asarray(rgba, dtype=_FLOAT).reshape(4)))
        else:
            mesh = MeshData(mesh.vertices, mesh.faces, mesh.normals)
        parts.append(transform_mesh(mesh, element.origin))
    if not parts:
        return None
    merged = merge_meshes(parts)
    return None if merged.is_empty else merged


def _find_link(robot: RobotLike, link: str | int | LinkLike) -> Any:
    names = list(robot.link_names)
    if isinstance(link, str):
        if link not in names:
            raise MeshError(f"robot has no link {link!r}; links are {names}")
        return robot.links[names.index(link)]
    if isinstance(link, int | np.integer):
        if not 0 <= int(link) < len(names):
            raise MeshError(f"link index {link} out of range for a robot with {len(names)} links")
        return robot.links[int(link)]
    return link


def _load_file(path: Path, suffix: str, collada_up_axis: bool) -> MeshData:
    import trimesh

    unit_m, up_axis = _collada_asset(path) if suffix == ".dae" else (1.0, "Z_UP")
    if not collada_up_axis:
        up_axis = "Z_UP"
    trimesh_log = logging.getLogger("trimesh")
    level = trimesh_log.level
    trimesh_log.setLevel(logging.CRITICAL)  # missing textures and bump maps are expected; they cost only colour
    try:
        loaded: Any = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for broken files
        raise MeshError(f"cannot read mesh {path}: {exc}") from None
    finally:
        trimesh_log.setLevel(level)
    linear_colors = suffix in _LINEAR_SUFFIXES
    parts: list[MeshData] = []
    for node in loaded.graph.nodes_geometry:
        T_file_part, geometry_name = loaded.graph[node]
        geometry = loaded.geometry.get(geometry_name)
        if not isinstance(geometry, trimesh.Trimesh) or len(geometry.faces) == 0:
            continue
        parts.append(_part_mesh(geometry, np.asarray(T_file_part, dtype=_FLOAT), linear_colors))
    mesh = merge_meshes(parts)
    T_zup_file = _up_axis_transform(up_axis)
    if unit_m != 1.0 or up_axis != "Z_UP":
        mesh = transform_mesh(mesh, T_zup_file, (unit_m, unit_m, unit_m))
    return mesh


def _part_mesh(geometry: Any, T_file_part: NDArray[np.float64], linear_colors: bool) -> MeshData:
    vertices = np.asarray(geometry.vertices, dtype=_FLOAT)
    faces = np.asarray(geometry.faces, dtype=np.int64)
    normals: NDArray[np.float64] | None = None
    # trimesh keeps normals read from the file in its cache; never let it invent (and smooth) them here
    if "vertex_normals" in getattr(getattr(geometry, "_cache", None), "cache", {}):
        normals = np.asarray(geometry.vertex_normals, dtype=_FLOAT)
    colors = _vertex_colors(geometry, linear_colors)
    if normals is None or normals.shape != vertices.shape:
        mesh = crease_shaded(vertices, faces, colors=colors)
    else:
        mesh = MeshData(vertices, faces, _unit_rows(normals), colors, _uniform_rgba(colors))
    return transform_mesh(mesh, T_file_part)


def _vertex_colors(geometry: Any, linear_colors: bool) -> NDArray[np.float32] | None:
    visual = getattr(geometry, "visual", None)
    if visual is None:
        return None
    try:
        material = getattr(visual, "material", None)
        if material is not None:  # TextureVisuals: sample the image where there is one, else the material colour
            has_image = getattr(material, "image", None) is not None or getattr(material, "baseColorTexture", None)
            if has_image and getattr(visual, "uv", None) is not None:
                rgba8 = np.asarray(visual.to_color().vertex_colors)
            else:
                rgba8 = np.asarray(material.main_color)
        elif visual.kind in ("vertex", "face"):
            rgba8 = np.asarray(visual.vertex_colors)
        else:
            return None
    except Exception:  # a missing or unreadable texture image costs the colour, never the mesh
        logging.getLogger(__name__).debug("no colours for a part", exc_info=True)
        return None
    n = len(geometry.vertices)
    if rgba8.ndim == 1 and rgba8.shape[0] in (3, 4):  # one colour for the whole part
        rgba8 = np.broadcast_to(rgba8, (n, rgba8.shape[0]))
    if rgba8.ndim != 2 or rgba8.shape[0] != n or rgba8.shape[1] not in (3, 4):
        return None
    if rgba8.shape[1] == 3:
        rgba8 = np.concatenate([rgba8, np.full((n, 1), 255, dtype=rgba8.dtype)], axis=1)
    rgba = rgba8.astype(np.float32) / 255.0
    return rgba if linear_colors else srgb_to_linear(rgba)


def _collada_asset(path: Path) -> tuple[float, str]:
    """``(metres per file unit, up axis)`` from a COLLADA file's top-level ``<asset>``."""
    from lxml import etree

    unit_m = 1.0
    up_axis = "Y_UP"  # the COLLADA default when <up_axis> is absent
    try:
        for _event, element in etree.iterparse(str(path), events=("end",), huge_tree=True):
            tag = etree.QName(element).localname
            if tag == "unit":
                unit_m = float(element.get("meter", "1"))
            elif tag == "up_axis" and element.text:
                up_axis = element.text.strip().upper()
            elif tag == "asset":
                break
    except (etree.XMLSyntaxError, ValueError) as exc:
        raise MeshError(f"cannot read COLLADA header of {path}: {exc}") from None
    if up_axis not in ("X_UP", "Y_UP", "Z_UP"):
        raise MeshError(f"COLLADA file {path} has an unknown <up_axis> {up_axis!r}; expected X_UP, Y_UP or Z_UP")
    return unit_m, up_axis


def _up_axis_transform(up_axis: str) -> NDArray[np.float64]:
    """``T_zup_file``: rotates a file's up axis onto +z (right-handed, as RViz/assimp do)."""
    T = np.eye(4)
    if up_axis == "Y_UP":  # (x, y, z) -> (x, -z, y)
        T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    elif up_axis == "X_UP":  # (x, y, z) -> (-z, y, x)
        T[:3, :3] = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
    return T


def _vertex_normals(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.float64]:
    """Area-weighted vertex normals; vertices on no face get +z."""
    normals = np.zeros_like(vertices)
    if len(faces):
        tri = vertices[faces]
        face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
        for corner in range(3):
            np.add.at(normals, faces[:, corner], face_normals)
    return _unit_rows(normals)


def _unit_rows(v: NDArray[np.float64]) -> NDArray[np.float64]:
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.where(norm > 1e-12, v / np.where(norm > 1e-12, norm, 1.0), np.array([0.0, 0.0, 1.0]))
    return np.asarray(out, dtype=_FLOAT)


def _uniform_rgba(colors: NDArray[np.float32] | None) -> NDArray[np.float32] | None:
    if colors is None or len(colors) == 0:
        return None
    first = colors[0]
    if np.all(np.abs(colors - first) < 1e-6):
        return np.asarray(first, dtype=np.float32).copy()
    return None


def _to_uint8(colors: NDArray[np.float32]) -> NDArray[np.uint8]:
    return np.asarray(np.round(np.clip(colors, 0.0, 1.0) * 255.0), dtype=np.uint8)


def _as_scale(scale: ArrayLike) -> NDArray[np.float64]:
    s = np.asarray(scale, dtype=_FLOAT).reshape(-1)
    if s.shape == (1,):
        s = np.repeat(s, 3)
    if s.shape != (3,) or not np.all(np.isfinite(s)):
        raise MeshError(f"scale must be three finite numbers, got {scale!r}")
    if np.any(s == 0.0):
        raise MeshError(f"scale {s.tolist()} has a zero component, which flattens the mesh; use a non-zero scale")
    return s


def _positive(value: float | None, what: str) -> float:
    if value is None or not np.isfinite(value) or value <= 0:
        raise MeshError(f"{what} must be a positive number of metres, got {value!r}")
    return float(value)


def _nonnegative(value: float | None, what: str) -> float:
    if value is None or not np.isfinite(value) or value < 0:
        raise MeshError(f"{what} must be a non-negative number of metres, got {value!r}")
    return float(value)
