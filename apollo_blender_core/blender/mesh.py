"""MeshData (numpy) -> ``bpy.types.Mesh`` through ``bpy.data`` and ``foreach_set`` (never ``bpy.ops``).

Meshes are cached by a key (for example the mesh file path, or robot + link + kind), so every copy of a robot
links the same datablocks: a ghost copy costs objects, not geometry. The cache survives saving and reloading a
``.blend`` because the key is stored on the mesh as the custom property ``apollo_mesh_key``.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from pathlib import Path
from typing import Any, Protocol

import bpy
import numpy as np

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MEAN_OFFSET_PROPERTY, assign_shared_material
from apollo_blender_core.errors import MeshError

MESH_KEY_PROPERTY = "apollo_mesh_key"
MIN_MEAN_COLOR = 1e-3  # a black mesh's mean, clamped so the material's division stays finite
MESH_RGBA_PROPERTY = "apollo_rgba"
"""Mesh custom property: the mesh's one colour (MeshData.rgba, linear RGBA), when it has one."""
DISK_CACHE_BYTES = 2 * 2**30
"""Budget of the on-disk MeshData cache; the least recently used files go first."""
DATA_CACHE_BYTES = 512 * 2**20
"""Budget of the in-process cache of loaded MeshData (so a new file, e.g. after ``read_factory_settings``, does not
parse the same mesh files again)."""
_cache: dict[str, str] = {}  # key -> mesh name; validated against the key property before use
_data_cache: OrderedDict[str, tuple[Any, int]] = OrderedDict()  # key -> (MeshData, bytes), least recent first


class MeshLike(Protocol):
    """What :func:`mesh_from_data` reads (``apollo_blender_core.model.meshes.MeshData`` has it)."""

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
    faces = _clean_faces(faces, len(vertices))
    mesh = bpy.data.meshes.new(name)
    n_faces = len(faces)
    mesh.vertices.add(len(vertices))
    compat.set_vertex_positions(mesh, vertices.reshape(-1))
    mesh.loops.add(3 * n_faces)
    compat.set_corner_vertices(mesh, np.ascontiguousarray(faces, dtype=np.int32).reshape(-1))
    mesh.polygons.add(n_faces)
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * n_faces, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    normals = getattr(data, "normals", None)
    if normals is not None and n_faces:
        _set_normals(mesh, np.asarray(normals, dtype=np.float64).reshape(-1, 3))
    colors = getattr(data, "colors", None)
    if colors is not None:
        colors_arr = np.asarray(colors, dtype=np.float32)
        if colors_arr.shape == (len(vertices), 3):
            colors_arr = np.concatenate([colors_arr, np.ones((len(vertices), 1), np.float32)], axis=1)
        if colors_arr.shape != (len(vertices), 4):
            raise MeshError(f"mesh {name!r}: colors must be (n, 4) RGBA per vertex, got shape {colors_arr.shape}")
        # the mean colour normalises the attribute in the shared material (Workbench shows the mean itself)
        mean = np.clip(_area_weighted_mean(colors_arr[:, :3], vertices, faces), MIN_MEAN_COLOR, None)
        mesh[MEAN_OFFSET_PROPERTY] = [float(v) - 1.0 for v in mean]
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


CUSTOM_NORMALS_ANGLE_DEG = 10.0
CUSTOM_NORMALS_FRACTION = 0.005
"""Given vertex normals are stored as custom normals when more than this fraction of vertices differ from Blender's
own smooth-shading normals by more than ``CUSTOM_NORMALS_ANGLE_DEG``."""


def _set_normals(mesh: Any, normals: np.ndarray) -> None:
    """Shade smooth with the given vertex normals. Loaders split vertices at creases, so Blender's own smooth
    normals usually agree with them; custom normals (slow to set, and per-corner memory) only where they differ."""
    if normals.shape != (len(mesh.vertices), 3) or not np.all(np.isfinite(normals)):
        return
    compat.shade_smooth(mesh)
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    unit = np.where(lengths > 1e-12, normals / np.maximum(lengths, 1e-12), 0.0)
    own = compat.vertex_normals(mesh).reshape(-1, 3)
    # loose vertices (Blender: zero normal) and zero given normals do not count
    counted = (np.abs(own).sum(axis=1) > 0.5) & (lengths[:, 0] > 1e-12)
    cosines = np.einsum("ij,ij->i", own[counted], unit[counted])
    # a few stray vertices (on sliver triangles) do not show; a real difference in shading touches many
    differing = np.count_nonzero(cosines < np.cos(np.radians(CUSTOM_NORMALS_ANGLE_DEG)))
    if differing > CUSTOM_NORMALS_FRACTION * max(cosines.size, 1):
        mesh.normals_split_custom_set_from_vertices(unit.astype(np.float32))


def _area_weighted_mean(values: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mean of per-vertex ``values (n, k)`` weighted by the surface area around each vertex (a third of each
    adjacent triangle), so densely meshed small details do not outweigh large plain surfaces."""
    if len(values) == 0:
        return np.ones(values.shape[1])
    if len(faces) == 0:
        return values.mean(axis=0)
    corners = vertices.astype(np.float32, copy=False)[faces]  # a colour weight needs no float64 precision
    edges_a, edges_b = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    areas = 0.5 * np.sqrt(np.einsum("ij,ij->i", *([np.cross(edges_a, edges_b)] * 2)))
    weights = np.bincount(faces.reshape(-1), weights=np.repeat(areas / 3.0, 3), minlength=len(values))
    total = float(weights.sum())
    return values.mean(axis=0) if total <= 0.0 else (weights[:, None] * values).sum(axis=0) / total


def _clean_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Drop degenerate triangles (a repeated vertex) and repeated triangles: Blender's mesh code assumes neither
    (custom normals on such faces crash it), and they draw nothing."""
    if faces.size == 0:
        return faces
    degenerate = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if np.any(degenerate):
        faces = faces[~degenerate]
    ordered = np.sort(faces, axis=1)
    if n_vertices < 2**21:  # one int64 per triangle: far faster than np.unique over rows
        keys = (ordered[:, 0] << 42) | (ordered[:, 1] << 21) | ordered[:, 2]
        _, first = np.unique(keys, return_index=True)
    else:
        _, first = np.unique(ordered, axis=0, return_index=True)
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


def cached_mesh(key: str, build: Any, name: str, *, persistent: bool = False) -> Any:
    """The mesh cached under ``key``, or ``mesh_from_data(build(), name, key=key)`` when there is none.

    ``build`` is a zero-argument callable returning MeshData (called only on a miss); returns None when it
    returns None (a link without geometry). Parsed MeshData is kept in this process; with ``persistent`` (for
    keys that change whenever their source files do) also on disk, in :func:`mesh_cache_dir`, so the next process
    skips parsing mesh files.
    """
    mesh = find_cached_mesh(key)
    if mesh is not None:
        return mesh
    if key in _data_cache:
        _data_cache.move_to_end(key)
        data = _data_cache[key][0]
    else:
        data = _load_from_disk(key) if persistent else None
        if data is None:
            data = build()
            if persistent and data is not None:
                _save_to_disk(key, data)
        _remember_data(key, data)
    if data is None:
        return None
    return mesh_from_data(data, name, key=key)


def cache_root() -> Path | None:
    """apollo_blender's cache folder: ``$APOLLO_BLENDER_CACHE``, default ``~/.cache/apollo_blender``; None when
    ``APOLLO_BLENDER_CACHE`` is ``off``."""
    base = os.environ.get("APOLLO_BLENDER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "apollo_blender")
    if base.lower() in ("off", "0", "none"):
        return None
    return Path(base)


def mesh_cache_dir() -> Path | None:
    """Folder of the on-disk MeshData cache, ``<cache root>/meshes`` (None when the cache is off)."""
    root = cache_root()
    return None if root is None else root / "meshes"


def _loader_stamp() -> str:
    """Changes whenever the mesh loader's code does, so a fixed loader never meets data an older one parsed."""
    from apollo_blender_core.model import link_meshes, mesh_files, meshes

    stats = [Path(str(module.__file__)).stat() for module in (meshes, mesh_files, link_meshes)]
    return "-".join(f"{stat.st_mtime_ns}-{stat.st_size}" for stat in stats)


def _disk_path(key: str) -> Path | None:
    folder = mesh_cache_dir()
    if folder is None:
        return None
    digest = hashlib.sha1(f"{key}\n{_loader_stamp()}".encode()).hexdigest()
    return folder / f"{digest}.npz"


_ARRAYS = ("vertices", "faces", "normals", "colors", "rgba")


def _load_from_disk(key: str) -> Any:
    path = _disk_path(key)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as stored:
            if str(stored["key"]) != key:
                return None
            arrays: dict[str, Any] = {name: stored[name] if name in stored.files else None for name in _ARRAYS}
        os.utime(path)  # recently used: pruned last
    except (OSError, ValueError, KeyError):
        return None  # a damaged cache file is rebuilt
    from apollo_blender_core.model.meshes import MeshData

    return MeshData(**arrays)


def _save_to_disk(key: str, data: Any) -> None:
    path = _disk_path(key)
    if path is None:
        return
    arrays = {name: np.asarray(getattr(data, name)) for name in _ARRAYS if getattr(data, name, None) is not None}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(partial, key=np.array(key), **arrays)
        os.replace(partial, path)
        _prune_disk_cache(path.parent, keep=path)
    except OSError:
        return  # the cache is an optimisation: a read-only home just means parsing again next time


def _prune_disk_cache(folder: Path, *, keep: Path) -> None:
    """Keep the disk cache under ``DISK_CACHE_BYTES``, dropping the least recently used files first (never
    ``keep``, the file just written)."""
    entries = []
    for entry in os.scandir(folder):
        if entry.name.endswith(".npz") and ".tmp." not in entry.name and entry.path != str(keep):
            stat = entry.stat()
            entries.append((stat.st_mtime, stat.st_size, entry.path))
    total = sum(size for _, size, _ in entries)
    for _, size, file_path in sorted(entries):
        if total <= DISK_CACHE_BYTES:
            break
        Path(file_path).unlink(missing_ok=True)
        total -= size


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


def mean_color(mesh: Any) -> tuple[float, float, float] | None:
    """The mean RGB of a mesh's colour attribute (as stored by :func:`mesh_from_data`), or None."""
    offset = mesh.get(MEAN_OFFSET_PROPERTY) if mesh is not None else None
    if offset is None:
        return None
    r, g, b = (float(v) + 1.0 for v in offset)
    return (r, g, b)


def has_color_attribute(mesh: Any) -> bool:
    """Whether ``mesh`` carries the per-vertex colour attribute the shared material reads."""
    return mesh is not None and COLOR_ATTRIBUTE in mesh.color_attributes
