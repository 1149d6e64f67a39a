"""Triangle meshes as numpy arrays: :class:`MeshData`, its transforms, merging and crease shading.

Colours are linear RGBA (:mod:`apollo_blender_core.model.colors` converts display colours). The files
these meshes come from are read by :mod:`apollo_blender_core.model.mesh_files`; the meshes of URDF links and
primitives are made by :mod:`apollo_blender_core.model.link_meshes`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    import trimesh

from apollo_blender_core.errors import MeshError
from apollo_blender_core.model.colors import srgb_to_linear

__all__ = [
    "CREASE_ANGLE_RAD",
    "DEFAULT_LINEAR_RGBA",
    "MeshData",
    "as_scale",
    "crease_shaded",
    "merge_meshes",
    "transform_mesh",
    "uniform_rgba",
    "unit_rows",
]

# Faces meeting at more than this angle get split normals (hard edge).
CREASE_ANGLE_RAD = float(np.radians(30.0))

_FLOAT = np.float64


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

    def to_trimesh(self) -> trimesh.Trimesh:
        """This mesh as a ``trimesh.Trimesh`` (no processing; colours as uint8 linear)."""
        import trimesh

        kwargs: dict[str, Any] = {}
        if self.normals is not None:
            kwargs["vertex_normals"] = self.normals
        if self.colors is not None:
            kwargs["vertex_colors"] = _to_uint8(self.colors)
        return trimesh.Trimesh(self.vertices, self.faces, process=False, **kwargs)


def transform_mesh(mesh: MeshData, T: ArrayLike | None = None, scale: ArrayLike = (1.0, 1.0, 1.0)) -> MeshData:
    """Scale per axis, then apply the ``(4, 4)`` transform ``T`` (e.g. ``T_link_geometry``).

    A negative scale (a mirror) would turn the mesh inside out; faces are re-wound so that normals and winding
    still face outward.
    """
    scale_xyz = as_scale(scale)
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
            normals = unit_rows(normals)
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
    return MeshData(vertices, faces, normals, colors, uniform_rgba(colors))


DEFAULT_LINEAR_RGBA = srgb_to_linear((0.8, 0.8, 0.8, 1.0))
"""Colour given to uncoloured parts merged with coloured ones (RViz's default light grey), linear."""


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
        return MeshData(v, f, np.tile([0.0, 0.0, 1.0], (len(v), 1)), rgba, uniform_rgba(rgba))
    # weld: vertices at the same position (to ~1e-9 m) and of the same colour become one
    key = np.round(v / 1e-9).astype(np.int64)
    if rgba is not None:
        key = np.concatenate([key, np.round(rgba * 1000).astype(np.int64)], axis=1)
    _, weld = np.unique(key, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    fw = weld[f]
    tri = v[f]
    area_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    unit_normals = unit_rows(area_normals)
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
    corner_normals[order] = unit_rows(corner_normals_sorted)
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
        uniform_rgba(out_colors),
    )


def _vertex_normals(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.float64]:
    """Area-weighted vertex normals; vertices on no face get +z."""
    normals = np.zeros_like(vertices)
    if len(faces):
        tri = vertices[faces]
        face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
        for corner in range(3):
            np.add.at(normals, faces[:, corner], face_normals)
    return unit_rows(normals)


def unit_rows(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each row of ``v (n, 3)`` scaled to unit length; rows of (near) zero length become +z."""
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.where(norm > 1e-12, v / np.where(norm > 1e-12, norm, 1.0), np.array([0.0, 0.0, 1.0]))
    return np.asarray(out, dtype=_FLOAT)


def uniform_rgba(colors: NDArray[np.float32] | None) -> NDArray[np.float32] | None:
    """The one colour ``(4,)`` of ``colors (n, 4)`` when every vertex has it, else None."""
    if colors is None or len(colors) == 0:
        return None
    first = colors[0]
    if np.all(np.abs(colors - first) < 1e-6):
        return np.asarray(first, dtype=np.float32).copy()
    return None


def _to_uint8(colors: NDArray[np.float32]) -> NDArray[np.uint8]:
    return np.asarray(np.round(np.clip(colors, 0.0, 1.0) * 255.0), dtype=np.uint8)


def as_scale(scale: ArrayLike) -> NDArray[np.float64]:
    """A per-axis scale ``(3,)`` from one number or three, refused when not finite or zero on an axis."""
    s = np.asarray(scale, dtype=_FLOAT).reshape(-1)
    if s.shape == (1,):
        s = np.repeat(s, 3)
    if s.shape != (3,) or not np.all(np.isfinite(s)):
        raise MeshError(f"scale must be three finite numbers, got {scale!r}")
    if np.any(s == 0.0):
        raise MeshError(f"scale {s.tolist()} has a zero component, which flattens the mesh; use a non-zero scale")
    return s


