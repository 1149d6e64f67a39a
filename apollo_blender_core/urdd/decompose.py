"""Convex hulls and convex decompositions of link meshes, with a content-addressed cache.

Decomposition uses V-HACD 4 through the ``vhacdx`` wheel (see ``docs/urdd.md`` for why not CoACD): on a UR5 forearm
5 s against 48 s for CoACD on the same loaded 2-core machine, and minutes for CoACD on the shoulder. It is an optional
dependency (``pip install apollo_blender[decompose]``); without it builds skip decompositions and say so.

Cache: one ``.npz`` per (mesh content, library version, parameters), in ``$APOLLO_BLENDER_CACHE`` or
``$XDG_CACHE_HOME/apollo_blender/convex_decomposition`` (default ``~/.cache/apollo_blender/convex_decomposition``).
Rebuilding an unchanged robot reads every decomposition from there.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import URDDError

DECOMPOSITION_LIBRARY = "vhacdx"


class NoVolumeError(URDDError):
    """A mesh (or a piece of one) spans no volume, so it has no convex hull or decomposition."""


VHACD_PARAMETERS: dict[str, Any] = {
    "maxConvexHulls": 10,  # the original URDDs hold 6-9 pieces per UR5 link
    "resolution": 50_000,  # voxels; 8x below V-HACD's default: several times faster, the same at link scale
    "minimumVolumePercentErrorAllowed": 1.0,
    "maxRecursionDepth": 6,  # at most 64 candidate pieces before merging down to maxConvexHulls: halves the time
    "shrinkWrap": True,  # snap hull vertices back onto the source surface
    "fillMode": "flood",  # closed meshes; open ones are retried with "raycast"
    "maxNumVerticesPerCH": 64,
    "asyncACD": False,  # we parallelise over links; V-HACD's own threads would oversubscribe the cores
    "minEdgeLength": 2,
    "findBestPlane": False,
}
"""The V-HACD parameters every decomposition is made with (also written into the URDD module)."""

Piece = tuple[NDArray[np.float64], NDArray[np.int64]]


class DecompositionUnavailableError(URDDError):
    """The decomposition library is not installed."""


def library_version() -> str | None:
    """Installed version of the decomposition library, or None when it is missing."""
    try:
        return metadata.version(DECOMPOSITION_LIBRARY)
    except metadata.PackageNotFoundError:
        return None


def default_cache_dir() -> Path:
    """Where decompositions are cached (see the module docstring)."""
    override = os.environ.get("APOLLO_BLENDER_CACHE")
    if override:
        return Path(override).expanduser() / "convex_decomposition"
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "apollo_blender" / "convex_decomposition"


def mesh_key(vertices: NDArray[np.float64], faces: NDArray[np.int64], parameters: Mapping[str, Any]) -> str:
    """Content hash of a mesh and the decomposition settings (hex SHA-256)."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    settings = {"library": DECOMPOSITION_LIBRARY, "version": library_version(), "parameters": dict(parameters)}
    digest.update(json.dumps(settings, sort_keys=True).encode())
    return digest.hexdigest()


def flatness_reason(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> str | None:
    """Why a mesh has no volume to hull or decompose (empty, a point, a line, flat), or None when it has one."""
    if len(faces) == 0 or len(vertices) == 0:
        return "empty mesh (no triangles)"
    centred = vertices - vertices.mean(axis=0)
    singular = np.zeros(3)
    values = np.linalg.svd(centred, compute_uv=False)
    singular[: len(values)] = values[:3]
    if singular[0] <= 1e-12:
        return "all vertices at one point"
    if singular[1] <= 1e-9 * singular[0]:
        return "degenerate mesh (all vertices on one line)"
    if singular[2] <= 1e-9 * singular[0]:
        return "flat mesh (all vertices in one plane)"
    return None


def convex_hull(vertices: NDArray[np.float64]) -> Piece:
    """Convex hull ``(vertices (k, 3), faces (f, 3))`` with outward winding (qhull through scipy).

    Raises:
        NoVolumeError: the points span no volume.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(vertices)
    except QhullError as exc:
        raise NoVolumeError(f"qhull failed: {str(exc).splitlines()[0]}") from None
    used = np.unique(hull.simplices)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    hull_vertices = np.asarray(vertices[used], dtype=np.float64)
    faces = remap[hull.simplices]
    # qhull's simplices are unordered: orient each face away from the hull's inside
    centre = hull_vertices.mean(axis=0)
    tri = hull_vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = np.einsum("ij,ij->i", normal, tri[:, 0] - centre) < 0
    faces[inward] = faces[inward][:, ::-1]
    return hull_vertices, faces


def decompose(vertices: NDArray[np.float64], faces: NDArray[np.int64], parameters: Mapping[str, Any]) -> list[Piece]:
    """Convex pieces of a mesh with V-HACD; each piece re-hulled so it is exactly convex and outward-wound.

    Raises:
        DecompositionUnavailableError: vhacdx is not installed.
        NoVolumeError: V-HACD produced nothing usable.
    """
    try:
        import vhacdx
    except ImportError:
        raise DecompositionUnavailableError(
            "convex decomposition needs the vhacdx package (pip install vhacdx, or apollo_blender[decompose])"
        ) from None
    points = np.ascontiguousarray(vertices, dtype=np.float64)
    triangles = np.ascontiguousarray(faces, dtype=np.uint32)
    settings = dict(parameters)
    raw = vhacdx.compute_vhacd(points, triangles, **settings)
    if not raw and settings.get("fillMode") == "flood":
        settings["fillMode"] = "raycast"  # open meshes: flood fill finds no inside
        raw = vhacdx.compute_vhacd(points, triangles, **settings)
    pieces: list[Piece] = []
    for piece_vertices, _piece_faces in raw:
        piece_vertices = np.asarray(piece_vertices, dtype=np.float64)
        if flatness_reason(piece_vertices, np.zeros((1, 3), dtype=np.int64)) is not None:
            continue
        try:
            pieces.append(convex_hull(piece_vertices))
        except NoVolumeError:
            continue
    if not pieces:
        raise NoVolumeError("V-HACD returned no convex pieces")
    return pieces


def cached_decompose(
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    parameters: Mapping[str, Any],
    cache_dir: Path | None,
) -> tuple[list[Piece], bool]:
    """:func:`decompose` through the cache: ``(pieces, cache_hit)``. ``cache_dir`` None disables the cache."""
    key = mesh_key(vertices, faces, parameters)
    path = None if cache_dir is None else Path(cache_dir) / key[:2] / f"{key}.npz"
    cached = None if path is None else _read_cache(path)
    if cached is not None:
        return cached, True
    pieces = decompose(vertices, faces, parameters)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {"count": np.array(len(pieces))}
        for i, (piece_vertices, piece_faces) in enumerate(pieces):
            arrays[f"v{i}"] = piece_vertices
            arrays[f"f{i}"] = piece_faces
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)  # atomic: parallel builds never read half a file
    return pieces, False


def load_cached(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], parameters: Mapping[str, Any], cache_dir: Path | None
) -> list[Piece] | None:
    """The cached decomposition of this mesh, or None (not cached, or no cache)."""
    if cache_dir is None:
        return None
    key = mesh_key(vertices, faces, parameters)
    return _read_cache(Path(cache_dir) / key[:2] / f"{key}.npz")


def _read_cache(path: Path) -> list[Piece] | None:
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            count = int(data["count"])
            return [(np.asarray(data[f"v{i}"]), np.asarray(data[f"f{i}"])) for i in range(count)]
    except (OSError, KeyError, ValueError):
        return None  # a damaged cache entry is recomputed and overwritten


def decompose_job(
    job: tuple[int, NDArray[np.float64], NDArray[np.int64], dict[str, Any], str | None],
) -> tuple[int, list[Piece] | None, bool, str | None]:
    """Worker entry point: ``(link index, pieces or None, cache hit, error)``; never raises for a bad mesh."""
    link_index, vertices, faces, parameters, cache_dir = job
    try:
        pieces, hit = cached_decompose(vertices, faces, parameters, None if cache_dir is None else Path(cache_dir))
    except DecompositionUnavailableError:
        raise
    except Exception as exc:  # V-HACD and qhull fail in many ways on broken meshes; the build goes on
        return link_index, None, False, f"{type(exc).__name__}: {exc}"
    return link_index, pieces, hit, None
