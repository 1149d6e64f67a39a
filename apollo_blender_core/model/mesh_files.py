"""Mesh files into numpy: COLLADA (.dae), STL (binary and ASCII), OBJ (+MTL), glTF/GLB, PLY and OFF.

Everything comes back as a :class:`~apollo_blender_core.model.meshes.MeshData` in metres, with vertex normals and,
where the file has any colour information (materials, vertex colours, textures), linear RGBA vertex colours. Every
part of a file is merged into one mesh with the file's own node transforms applied.

Colour spaces: glTF stores linear colours (its specification says so); COLLADA and OBJ/MTL colours and texture images
are display (sRGB) colours, as RViz shows them, and are converted to linear here.

COLLADA: ``<unit meter>`` is applied (trimesh reports but does not apply it). ``<up_axis>`` is read and, by default,
treated the way ROS tools treat it (RViz, Gazebo and most assimp-based robotics loaders set
``AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION``): as Z-up geometry whatever the tag says. Real descriptions depend on
this: robotiq_2f_85's collision DAEs are tagged ``Y_UP`` yet their vertices coincide with the ``Z_UP``-tagged
visuals; rotating them by the tag would put them 90 degrees off. ``load_mesh(..., collada_up_axis=True)`` rotates by
the tag as the COLLADA specification reads.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import MeshError
from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.model.meshes import (
    MeshData,
    as_scale,
    crease_shaded,
    merge_meshes,
    transform_mesh,
    uniform_rgba,
    unit_rows,
)

__all__ = ["MESH_SUFFIXES", "load_mesh"]

MESH_SUFFIXES = (".dae", ".stl", ".obj", ".glb", ".gltf", ".ply", ".off")
"""File suffixes :func:`load_mesh` reads (lower case)."""

_LINEAR_SUFFIXES = (".glb", ".gltf")
_log = logging.getLogger(__name__)
_FLOAT = np.float64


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
    if not np.allclose(as_scale(scale), 1.0):
        mesh = transform_mesh(mesh, None, scale)
    return mesh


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
        parts.append(_part_mesh(geometry, np.asarray(T_file_part, dtype=_FLOAT), linear_colors, path))
    mesh = merge_meshes(parts)
    T_zup_file = _up_axis_transform(up_axis)
    if unit_m != 1.0 or up_axis != "Z_UP":
        mesh = transform_mesh(mesh, T_zup_file, (unit_m, unit_m, unit_m))
    return mesh


def _part_mesh(geometry: Any, T_file_part: NDArray[np.float64], linear_colors: bool, path: Path) -> MeshData:
    vertices = np.asarray(geometry.vertices, dtype=_FLOAT)
    faces = np.asarray(geometry.faces, dtype=np.int64)
    normals: NDArray[np.float64] | None = None
    # trimesh keeps normals read from the file in its cache; never let it invent (and smooth) them here
    if "vertex_normals" in getattr(getattr(geometry, "_cache", None), "cache", {}):
        normals = np.asarray(geometry.vertex_normals, dtype=_FLOAT)
    colors = _vertex_colors(geometry, linear_colors, path)
    if normals is None or normals.shape != vertices.shape:
        mesh = crease_shaded(vertices, faces, colors=colors)
    else:
        mesh = MeshData(vertices, faces, unit_rows(normals), colors, uniform_rgba(colors))
    return transform_mesh(mesh, T_file_part)


def _vertex_colors(geometry: Any, linear_colors: bool, path: Path) -> NDArray[np.float32] | None:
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
    except (OSError, ValueError, IndexError) as exc:  # an unreadable texture image costs the colour, never the mesh
        _log.warning("%s: a part's colours could not be read (%s: %s); it is loaded without them",
                     path, type(exc).__name__, exc)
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


