"""What a replayed display object shows at a frame, read back through Blender's evaluated geometry (bpy)."""

from __future__ import annotations

from typing import Any

import numpy as np


def evaluated_points(bpy: Any, obj: Any, frame: int) -> np.ndarray:
    """(n, 3) world positions of the evaluated point cloud of ``obj`` at ``frame``."""
    bpy.context.scene.frame_set(frame)
    geometry = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).evaluated_geometry()
    cloud = geometry.pointcloud
    if cloud is None or len(cloud.points) == 0:
        return np.zeros((0, 3))
    positions = np.empty(len(cloud.points) * 3, np.float32)
    cloud.attributes["position"].data.foreach_get("vector", positions)
    M = np.array(obj.matrix_world)
    return positions.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def evaluated_point_count(bpy: Any, obj: Any, frame: int) -> int:
    return len(evaluated_points(bpy, obj, frame))
