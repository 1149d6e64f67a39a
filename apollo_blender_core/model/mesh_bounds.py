"""The bounding box of a mesh file without loading it where its header or layout gives it (pure numpy).

Binary glTF (GLB) written as one untransformed node per mesh is read from its accessors' ``min``/``max`` and binary
STL straight from its triangle records; any other file is loaded once with
:func:`~apollo_blender_core.model.mesh_files.load_mesh`. A replay's automatic camera, lights and ground are fitted to
these boxes (:mod:`apollo_blender_core.planning.framing`).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
_GLB_MAGIC = b"glTF"
_GLTF_TRANSFORM_KEYS = ("matrix", "translation", "rotation", "scale")
_STL_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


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
    return min_max_corners(np.concatenate([both[:, 0], both[:, 1]]))


def _binary_stl_bounds(path: Path) -> FloatArray | None:
    data = path.read_bytes()
    if len(data) < 84:
        return None
    count = struct.unpack("<I", data[80:84])[0]
    if count == 0 or len(data) != 84 + count * _STL_RECORD.itemsize:
        return None  # ASCII STL
    return min_max_corners(np.frombuffer(data, _STL_RECORD, count, 84)["vertices"].reshape(-1, 3))


def min_max_corners(points: Any) -> FloatArray:
    """``(2, 3)`` min and max corner of ``points (n, 3)``."""
    p = np.asarray(points, np.float64)
    return np.stack([p.min(axis=0), p.max(axis=0)])
