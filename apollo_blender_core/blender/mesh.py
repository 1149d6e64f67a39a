"""MeshData (numpy) -> ``bpy.types.Mesh`` through ``bpy.data`` and ``foreach_set`` (never ``bpy.ops``).

Meshes are cached by a key (for example the mesh file path, or robot + link + kind), so every copy of a robot
links the same datablocks: a ghost copy costs objects, not geometry. The cache survives saving and reloading a
``.blend`` because the key is stored on the mesh as the custom property ``apollo_mesh_key``.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Protocol

import bpy
import numpy as np

from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, assign_shared_material
from apollo_blender_core.errors import MeshError

MESH_KEY_PROPERTY = "apollo_mesh_key"
MESH_RGBA_PROPERTY = "apollo_rgba"
"""Mesh custom property: the mesh's one colour (MeshData.rgba, linear RGBA), when it has one."""
DATA_CACHE_BYTES = 512 * 2**20
"""Budget of the in-process cache of loaded MeshData (so a new file, e.g. after ``read_factory_settings``, does not
parse the same mesh files again)."""
_cache: dict[str, str] = {}  # key -> mesh name; validated against the key property before use
_data_cache: OrderedDict[str, tuple[Any, int]] = OrderedDict()  # key -> (MeshData, bytes), least recent first


class MeshLike(Protocol):
    """What :func:`mesh_from_data` reads (``apollo_blender_core.meshes.MeshData`` has it)."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    colors: np.ndarray | None


def mesh_from_data(data: MeshLike, name: str, *, key: str | None = None) -> Any:
    """Build a new Blender mesh from numpy arrays, with the shared material.

    Args:
        data: ``vertices (n, 3)`` metres, ``faces (m, 3)`` vertex indices, optional vertex ``normals (n, 3)``
            (the mesh is then shaded smooth with them) and ``colors (n, 4)`` linear RGBA (stored as the
            ``apollo_color`` point attribute).
        name: datablock name (Blender may append ``.001``).
        key: optional cache key stored on the mesh (see :func:`cached_mesh`).
    """
    vertices = np.ascontiguousarray(np.asarray(data.vertices, dtype=np.float32).reshape(-1, 3))
    faces = np.asarray(data.faces, dtype=np.int64)
    if faces.size == 0:
        faces = faces.reshape(0, 3)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"mesh {name!r}: faces must be (m, 3) triangles, got shape {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise MeshError(f"mesh {name!r}: a face refers to vertex {int(faces.max())} but there are only "
                        f"{len(vertices)} vertices; the mesh file is corrupt")
    if not np.all(np.isfinite(vertices)):
        raise MeshError(f"mesh {name!r}: vertices contain NaN or inf")
    faces = _clean_faces(faces)
    mesh = bpy.data.meshes.new(name)
    n_faces = len(faces)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.reshape(-1))
    mesh.loops.add(3 * n_faces)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).reshape(-1))
    mesh.polygons.add(n_faces)
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * n_faces, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    normals = getattr(data, "normals", None)
    if normals is not None and n_faces:
        normals_arr = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        if normals_arr.shape == vertices.shape and np.all(np.isfinite(normals_arr)):
            mesh.polygons.foreach_set("use_smooth", np.ones(n_faces, dtype=bool))
            lengths = np.linalg.norm(normals_arr, axis=1, keepdims=True)
            unit = np.where(lengths > 1e-12, normals_arr / np.maximum(lengths, 1e-12), 0.0)
            mesh.normals_split_custom_set_from_vertices(unit.astype(np.float32))
    colors = getattr(data, "colors", None)
    if colors is not None:
        colors_arr = np.asarray(colors, dtype=np.float32)
        if colors_arr.shape == (len(vertices), 3):
            colors_arr = np.concatenate([colors_arr, np.ones((len(vertices), 1), np.float32)], axis=1)
        if colors_arr.shape != (len(vertices), 4):
            raise MeshError(f"mesh {name!r}: colors must be (n, 4) RGBA per vertex, got shape {colors_arr.shape}")
        attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
        attribute.data.foreach_set("color", np.ascontiguousarray(colors_arr).reshape(-1))
        mesh.color_attributes.active_color = attribute
        mesh.color_attributes.render_color_index = mesh.color_attributes.find(COLOR_ATTRIBUTE)
    rgba = getattr(data, "rgba", None)
    if rgba is not None:
        mesh[MESH_RGBA_PROPERTY] = [float(v) for v in np.asarray(rgba, dtype=np.float64).reshape(4)]
    assign_shared_material(mesh)
    if key is not None:
        mesh[MESH_KEY_PROPERTY] = key
        _cache[key] = mesh.name
    return mesh


def _clean_faces(faces: np.ndarray) -> np.ndarray:
    """Drop degenerate triangles (a repeated vertex) and repeated triangles: Blender's mesh code assumes neither
    (custom normals on such faces crash it), and they draw nothing."""
    if faces.size == 0:
        return faces
    degenerate = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if np.any(degenerate):
        faces = faces[~degenerate]
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    if first.size != len(faces):
        faces = faces[np.sort(first)]
    return faces


def find_cached_mesh(key: str) -> Any:
    """The mesh built earlier with ``key`` in the current file, or None."""
    name = _cache.get(key)
    mesh = bpy.data.meshes.get(name) if name is not None else None
    if mesh is not None and mesh.get(MESH_KEY_PROPERTY) == key:
        return mesh
    for candidate in bpy.data.meshes:  # e.g. after loading a .blend, or after a rename
        if candidate.get(MESH_KEY_PROPERTY) == key:
            _cache[key] = candidate.name
            return candidate
    _cache.pop(key, None)
    return None


def cached_mesh(key: str, build: Any, name: str) -> Any:
    """The mesh cached under ``key``, or ``mesh_from_data(build(), name, key=key)`` when there is none.

    ``build`` is a zero-argument callable returning MeshData (called only on a miss); returns None when it
    returns None (a link without geometry).
    """
    mesh = find_cached_mesh(key)
    if mesh is not None:
        return mesh
    if key in _data_cache:
        _data_cache.move_to_end(key)
        data = _data_cache[key][0]
    else:
        data = build()
        _remember_data(key, data)
    if data is None:
        return None
    return mesh_from_data(data, name, key=key)


def cached_mesh_data(key: str) -> Any:
    """The MeshData loaded for ``key`` in this process, or None."""
    entry = _data_cache.get(key)
    return None if entry is None else entry[0]


def _remember_data(key: str, data: Any) -> None:
    size = 0 if data is None else sum(int(getattr(getattr(data, name, None), "nbytes", 0))
                                      for name in ("vertices", "faces", "normals", "colors"))
    if size > DATA_CACHE_BYTES:
        return
    _data_cache[key] = (data, size)
    total = sum(entry[1] for entry in _data_cache.values())
    while total > DATA_CACHE_BYTES and _data_cache:
        _, (_, dropped) = _data_cache.popitem(last=False)
        total -= dropped


def has_color_attribute(mesh: Any) -> bool:
    """Whether ``mesh`` carries the per-vertex colour attribute the shared material reads."""
    return mesh is not None and COLOR_ATTRIBUTE in mesh.color_attributes
