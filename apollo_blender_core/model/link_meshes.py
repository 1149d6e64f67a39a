"""The meshes of URDF geometry: primitives (box, cylinder, sphere, capsule), mesh files, and whole links.

URDF ``<material>`` colours are display (sRGB) colours and are converted to linear here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from apollo_blender_core.errors import MeshError
from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.model.elements import Collision, Geometry, Link, Visual
from apollo_blender_core.model.mesh_files import load_mesh
from apollo_blender_core.model.meshes import MeshData, crease_shaded, merge_meshes, transform_mesh
from apollo_blender_core.model.robot import Robot

__all__ = ["link_collision_mesh", "link_visual_mesh", "primitive_mesh"]

# Tessellation of URDF primitives: fine enough for a close-up render, small enough for hundreds of links.
CYLINDER_SECTIONS = 48
SPHERE_SUBDIVISIONS = 3
CAPSULE_COUNT = (32, 32)

_FLOAT = np.float64


def primitive_mesh(geometry: Geometry) -> MeshData:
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


def link_visual_mesh(robot: Robot, link: str | int | Link) -> MeshData | None:
    """All visuals of ``link`` merged in the link frame, or None when it has none that can be loaded.

    A visual's colour is the mesh file's own (materials, vertex colours, textures) when it has one, as in RViz,
    else the URDF ``<material>`` colour; visuals whose mesh file is missing are left out (``robot.missing_meshes``
    lists them).
    """
    link_obj = _find_link(robot, link)
    return _merge_elements(link_obj.visuals, use_material=True)


def link_collision_mesh(robot: Robot, link: str | int | Link) -> MeshData | None:
    """All collision geometries of ``link`` merged in the link frame (no colours), or None."""
    link_obj = _find_link(robot, link)
    return _merge_elements(link_obj.collisions, use_material=False)


def _merge_elements(elements: Sequence[Visual | Collision], *, use_material: bool) -> MeshData | None:
    parts: list[MeshData] = []
    for element in elements:
        geometry = element.geometry
        if geometry.kind == "mesh" and (geometry.path is None or not geometry.path.is_file()):
            continue
        mesh = primitive_mesh(geometry)
        if use_material:
            rgba = element.rgba if isinstance(element, Visual) else None
            if mesh.colors is None and rgba is not None:
                mesh = mesh.with_uniform_color(srgb_to_linear(rgba))
        else:
            mesh = MeshData(mesh.vertices, mesh.faces, mesh.normals)
        parts.append(transform_mesh(mesh, element.origin))
    if not parts:
        return None
    merged = merge_meshes(parts)
    return None if merged.is_empty else merged


def _find_link(robot: Robot, link: str | int | Link) -> Link:
    names = robot.link_names
    if isinstance(link, str):
        if link not in names:
            raise MeshError(f"robot has no link {link!r}; links are {list(names)}")
        return robot.links[names.index(link)]
    if isinstance(link, int | np.integer):
        if not 0 <= int(link) < len(names):
            raise MeshError(f"link index {link} out of range for a robot with {len(names)} links")
        return robot.links[int(link)]
    return link


def _positive(value: float | None, what: str) -> float:
    if value is None or not np.isfinite(value) or value <= 0:
        raise MeshError(f"{what} must be a positive number of metres, got {value!r}")
    return float(value)


def _nonnegative(value: float | None, what: str) -> float:
    if value is None or not np.isfinite(value) or value < 0:
        raise MeshError(f"{what} must be a non-negative number of metres, got {value!r}")
    return float(value)
