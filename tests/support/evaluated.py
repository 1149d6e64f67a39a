"""What a replayed display object shows at a frame, read back through Blender's evaluated geometry (bpy)."""

from __future__ import annotations

from typing import Any

import numpy as np


def sphere_vertices() -> int:
    """Vertices of the icosphere a point becomes when points are shown as mesh (Workbench, EEVEE): Blender's Ico
    Sphere node of 1 subdivision is the 12-vertex icosahedron (imported here: the module needs bpy)."""
    from apollo_blender_core.blender.displays.points import SPHERE_SUBDIVISIONS

    return int(10 * 4 ** (SPHERE_SUBDIVISIONS - 1) + 2)


def evaluated_points(bpy: Any, obj: Any, frame: int) -> np.ndarray:
    """(n, 3) world positions of the points ``obj`` shows at ``frame``: its evaluated point cloud, or, with points
    shown as mesh spheres, the centre of each sphere."""
    bpy.context.scene.frame_set(frame)
    geometry = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).evaluated_geometry()
    if geometry.pointcloud is not None and len(geometry.pointcloud.points):
        data = geometry.pointcloud.attributes["position"].data
        positions = np.empty(len(data) * 3, np.float32)
        data.foreach_get("vector", positions)
        local = positions.reshape(-1, 3).astype(np.float64)
    elif geometry.mesh is not None and len(geometry.mesh.vertices):
        vertices = np.empty(len(geometry.mesh.vertices) * 3, np.float32)
        geometry.mesh.vertices.foreach_get("co", vertices)
        local = vertices.reshape(-1, sphere_vertices(), 3).astype(np.float64).mean(axis=1)
    else:
        return np.zeros((0, 3))
    M = np.array(obj.matrix_world)
    return local @ M[:3, :3].T + M[:3, 3]


def evaluated_point_count(bpy: Any, obj: Any, frame: int) -> int:
    return len(evaluated_points(bpy, obj, frame))
