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
from apollo_blender_core.meshes import MeshData, linear_to_srgb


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
        kwargs: dict[str, Any] = {}
        if mesh.colors is not None:
            srgb = linear_to_srgb(mesh.colors)
            kwargs["vertex_colors"] = np.asarray(np.round(np.clip(srgb, 0, 1) * 255), dtype=np.uint8)
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces, vertex_normals=mesh.normals, process=False, **kwargs)
        text = exchange.obj.export_obj(
            tm, include_normals=mesh.normals is not None, include_color=mesh.colors is not None, include_texture=False,
            header=None,
        )
        path.write_text(text, encoding="utf-8")
    elif suffix == ".stl":
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        path.write_bytes(exchange.stl.export_stl(tm))
    else:
        raise URDDError(f"cannot write mesh format {suffix!r} ({path}); expected .glb, .obj or .stl")
