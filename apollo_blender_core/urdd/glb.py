"""Writing link meshes as the URDD's STL, OBJ and binary glTF (GLB) files.

All three hold the link-frame coordinates as they are (Z up, metres), like the original tools' files: the original
Blender loader imports OBJ and glTF with Blender's Y-up conversion and then turns them back by -90 degrees about X.
GLB keeps vertex normals and linear vertex colours (``COLOR_0``); OBJ keeps normals and sRGB vertex colours
(``v x y z r g b``); binary STL keeps facet normals only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from apollo_blender_core.errors import URDDError
from apollo_blender_core.model.colors import linear_to_srgb
from apollo_blender_core.model.meshes import MeshData


def write_mesh(mesh: MeshData, path: Path) -> None:
    """Write ``mesh`` to ``path`` (``.glb``, ``.obj`` or ``.stl``), creating the folder."""
    import trimesh

    exchange: Any = trimesh.exchange
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".glb":
        data = exchange.gltf.export_glb(trimesh.Scene(mesh.to_trimesh()), include_normals=True)
        path.write_bytes(data)
    elif suffix == ".obj":
        path.write_text(obj_text(mesh), encoding="utf-8")
    elif suffix == ".stl":
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        path.write_bytes(exchange.stl.export_stl(tm))
    else:
        raise URDDError(f"cannot write mesh format {suffix!r} ({path}); expected .glb, .obj or .stl")


def obj_text(mesh: MeshData) -> str:
    """Wavefront OBJ text: ``v x y z [r g b]`` (sRGB vertex colours), ``vn``, and ``f a//a b//b c//c`` faces.

    Formatted with one C-level ``%`` per block: about 20x faster than trimesh's exporter on 20k vertices.
    """
    n = mesh.n_vertices
    if mesh.colors is not None:
        srgb = np.clip(linear_to_srgb(mesh.colors)[:, :3], 0.0, 1.0)
        block = np.concatenate([mesh.vertices, srgb], axis=1)
        vertices = ("v %.8f %.8f %.8f %.4f %.4f %.4f\n" * n) % tuple(block.ravel())
    else:
        vertices = ("v %.8f %.8f %.8f\n" * n) % tuple(mesh.vertices.ravel())
    parts = ["# apollo_blender URDD mesh (Z up, metres)\n", vertices]
    one_based = (mesh.faces + 1).astype(np.int64)
    if mesh.normals is not None:
        parts.append(("vn %.6f %.6f %.6f\n" * n) % tuple(mesh.normals.ravel()))
        parts.append(("f %d//%d %d//%d %d//%d\n" * len(one_based)) % tuple(np.repeat(one_based, 2, axis=1).ravel()))
    else:
        parts.append(("f %d %d %d\n" * len(one_based)) % tuple(one_based.ravel()))
    return "".join(parts)
