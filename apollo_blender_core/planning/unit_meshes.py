"""Unit meshes of the Blender primitives (pure numpy): one mesh per kind, shared by every object of that kind,
which an instance places by location, rotation and per-axis scale (:mod:`apollo_blender_core.planning.primitives`).

Metres. The shapes:
    cube      edge 1, centred on the origin (scale = edge lengths).
    cylinder  radius 1, height 1 along +z, centred (scale = (r, r, height)); also the shaft of lines.
    sphere    radius 1, centred (scale = radii).
    cone      base radius 1 at z = 0, tip at z = 1 (scale = (r, r, height)); arrow heads.
    arrow     one piece along +z, length 1 (shaft radius 0.035, head radius 0.08, head length 0.22); triad axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import GeometryError
from apollo_blender_core.model.meshes import MeshData

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ARROW_SHAFT_RADIUS = 0.035
ARROW_HEAD_RADIUS = 0.08
ARROW_HEAD_LENGTH = 0.22


@dataclass(frozen=True)
class UnitPrimitive:
    """One unit mesh: ``vertices (n, 3)`` metres, ``faces (m, 3)`` int64, ``smooth (m,)`` per-face smooth shading.

    Faces that must stay flat (cylinder caps, cube sides) have their own vertices, so smooth shading of the rest
    never bends their normals.
    """

    kind: str
    vertices: FloatArray
    faces: NDArray[np.int64]
    smooth: BoolArray

    def to_mesh_data(self) -> MeshData:
        """The same geometry as an :class:`apollo_blender_core.model.meshes.MeshData` (normals computed by Blender)."""
        return MeshData(vertices=self.vertices, faces=self.faces, normals=None, colors=None, rgba=None)


def _ring(sections: int) -> FloatArray:
    angles = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _check_sections(sections: int) -> None:
    if sections < 3:
        raise GeometryError(f"a round primitive needs at least 3 sections, got {sections}")


def _disc(
    center_z: float, radius: float, sections: int, facing_up: bool, offset: int
) -> tuple[FloatArray, NDArray[np.int64]]:
    """A flat fan: centre vertex then the ring; faces wound so their normal points +z when ``facing_up``."""
    ring = _ring(sections) * radius
    vertices = np.zeros((sections + 1, 3))
    vertices[0, 2] = center_z
    vertices[1:, :2] = ring
    vertices[1:, 2] = center_z
    i = np.arange(sections)
    a = 1 + i
    b = 1 + (i + 1) % sections
    faces = np.stack([np.zeros(sections, dtype=np.int64), a, b], axis=1) if facing_up else np.stack(
        [np.zeros(sections, dtype=np.int64), b, a], axis=1
    )
    return vertices, faces.astype(np.int64) + offset


def _side(
    z0: float, r0: float, z1: float, r1: float, sections: int, offset: int
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Outward-facing band between a ring of radius r0 at z0 and one of radius r1 at z1."""
    ring = _ring(sections)
    bottom = np.column_stack([ring * r0, np.full(sections, z0)])
    top = np.column_stack([ring * r1, np.full(sections, z1)])
    vertices = np.vstack([bottom, top])
    i = np.arange(sections)
    j = (i + 1) % sections
    faces = np.vstack([np.stack([i, j, sections + j], axis=1), np.stack([i, sections + j, sections + i], axis=1)])
    return vertices, faces.astype(np.int64) + offset


def _assemble(kind: str, parts: list[tuple[FloatArray, NDArray[np.int64], bool]]) -> UnitPrimitive:
    vertices = np.vstack([p[0] for p in parts])
    faces = np.vstack([p[1] for p in parts])
    smooth = np.concatenate([np.full(len(p[1]), p[2]) for p in parts])
    return UnitPrimitive(kind, vertices.astype(np.float64), faces.astype(np.int64), smooth.astype(bool))


def unit_cube() -> UnitPrimitive:
    """Cube of edge 1 centred on the origin; 24 vertices (4 per side) so every side shades flat."""
    parts: list[tuple[FloatArray, NDArray[np.int64], bool]] = []
    offset = 0
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            corners = np.zeros((4, 3))
            corners[:, axis] = 0.5 * sign
            corners[:, u] = [-0.5, 0.5, 0.5, -0.5]
            corners[:, v] = [-0.5, -0.5, 0.5, 0.5]
            # (u, v, axis) is right-handed, so counter-clockwise in (u, v) faces +axis.
            quad = np.array([[0, 1, 2], [0, 2, 3]]) if sign > 0 else np.array([[0, 2, 1], [0, 3, 2]])
            parts.append((corners, quad.astype(np.int64) + offset, False))
            offset += 4
    return _assemble("cube", parts)


def unit_cylinder(sections: int = 32) -> UnitPrimitive:
    """Cylinder of radius 1 and height 1 along +z, centred; smooth sides, flat caps."""
    _check_sections(sections)
    side_v, side_f = _side(-0.5, 1.0, 0.5, 1.0, sections, 0)
    top_v, top_f = _disc(0.5, 1.0, sections, True, len(side_v))
    bottom_v, bottom_f = _disc(-0.5, 1.0, sections, False, len(side_v) + len(top_v))
    return _assemble("cylinder", [(side_v, side_f, True), (top_v, top_f, False), (bottom_v, bottom_f, False)])


def unit_cone(sections: int = 32) -> UnitPrimitive:
    """Cone with base radius 1 at z = 0 and its tip at z = 1; smooth side, flat base."""
    _check_sections(sections)
    # The tip is a tiny capped ring instead of one shared vertex, so smooth shading keeps the side normals.
    side_v, side_f = _side(0.0, 1.0, 1.0, 1e-4, sections, 0)
    tip_v, tip_f = _disc(1.0, 1e-4, sections, True, len(side_v))
    base_v, base_f = _disc(0.0, 1.0, sections, False, len(side_v) + len(tip_v))
    return _assemble("cone", [(side_v, side_f, True), (tip_v, tip_f, False), (base_v, base_f, False)])


def unit_sphere(rings: int = 16, sections: int = 32) -> UnitPrimitive:
    """UV sphere of radius 1 centred on the origin, smooth shaded."""
    _check_sections(sections)
    if rings < 2:
        raise GeometryError(f"a sphere needs at least 2 rings, got {rings}")
    polar = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    ring = _ring(sections)
    body = np.concatenate(
        [np.column_stack([ring * np.sin(p), np.full(sections, np.cos(p))]) for p in polar], axis=0
    )
    vertices = np.vstack([[0.0, 0.0, 1.0], body, [0.0, 0.0, -1.0]])
    north, south = 0, len(vertices) - 1
    i = np.arange(sections)
    j = (i + 1) % sections
    faces = [np.stack([np.full(sections, north), 1 + i, 1 + j], axis=1)]
    for r in range(rings - 2):
        a, b = 1 + r * sections, 1 + (r + 1) * sections
        faces.append(np.stack([a + i, b + i, b + j], axis=1))
        faces.append(np.stack([a + i, b + j, a + j], axis=1))
    last = 1 + (rings - 2) * sections
    faces.append(np.stack([np.full(sections, south), last + j, last + i], axis=1))
    return _assemble("sphere", [(vertices, np.vstack(faces).astype(np.int64), True)])


def unit_arrow(sections: int = 24) -> UnitPrimitive:
    """One-piece arrow along +z from the origin, length 1: shaft, head cone and the caps between them."""
    _check_sections(sections)
    shaft_end = 1.0 - ARROW_HEAD_LENGTH
    shaft_v, shaft_f = _side(0.0, ARROW_SHAFT_RADIUS, shaft_end, ARROW_SHAFT_RADIUS, sections, 0)
    offset = len(shaft_v)
    base_v, base_f = _disc(0.0, ARROW_SHAFT_RADIUS, sections, False, offset)
    offset += len(base_v)
    head_v, head_f = _side(shaft_end, ARROW_HEAD_RADIUS, 1.0, 1e-4, sections, offset)
    offset += len(head_v)
    # The underside of the head is an annulus from the shaft out to the head rim (faces -z).
    under_v, under_f = _side(shaft_end, ARROW_SHAFT_RADIUS, shaft_end, ARROW_HEAD_RADIUS, sections, offset)
    offset += len(under_v)
    tip_v, tip_f = _disc(1.0, 1e-4, sections, True, offset)
    return _assemble(
        "arrow",
        [
            (shaft_v, shaft_f, True),
            (base_v, base_f, False),
            (head_v, head_f, True),
            (under_v, under_f, False),
            (tip_v, tip_f, False),
        ],
    )


UNIT_PRIMITIVES = {
    "cube": unit_cube,
    "cylinder": unit_cylinder,
    "cone": unit_cone,
    "sphere": unit_sphere,
    "arrow": unit_arrow,
}


def unit_primitive(kind: str) -> UnitPrimitive:
    """The unit mesh of one primitive kind (see the module docstring for each shape)."""
    try:
        return UNIT_PRIMITIVES[kind]()
    except KeyError:
        raise GeometryError(f"unknown primitive kind {kind!r}; choose one of {sorted(UNIT_PRIMITIVES)}") from None

