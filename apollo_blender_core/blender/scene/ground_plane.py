"""The ground plane under the subject (:func:`add_ground_plane`): a light grey square, a shadow catcher in Cycles."""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MESH_COLORS_PROPERTY, assign_shared_material
from apollo_blender_core.blender.scene.object_bounds import subject_bounds
from apollo_blender_core.errors import RenderError

GROUND_NAME = "apollo_ground"
GROUND_RGBA = (0.92, 0.92, 0.92, 1.0)
"""Linear RGBA of the ground plane: a shade off the white background, so that it is there without dominating."""
GROUND_SIZE_FACTOR = 1.5
GROUND_RGBA_PROPERTY = "apollo_ground_rgba"
GROUND_CATCHER_PROPERTY = "apollo_ground_shadow_catcher"


def add_ground_plane(
    objects: Any = None,
    *,
    z: float | None = 0.0,
    size: float | None = None,
    color: ArrayLike = GROUND_RGBA,
    shadow_catcher: bool = True,
    scene: Any | None = None,
    points: ArrayLike | None = None,
) -> Any:
    """A square ground plane under ``objects``; returns the plane object (replacing an earlier one).

    Args:
        z: height of the plane (default 0: where RViz draws its grid, the plane an arm is mounted on or a mobile
            robot drives on); None puts it under the lowest point.
        size: edge length in m (default: :data:`GROUND_SIZE_FACTOR` x the objects' extent, at least 0.5 m: a
            stage under the subject that catches its shadow, not a floor to the horizon).
        color: linear RGBA shown by Workbench/EEVEE (default :data:`GROUND_RGBA`, a light grey).
        shadow_catcher: in a Cycles render with a transparent background the plane then only shows the shadows
            cast on it (for compositing); an opaque render shows it as the other engines do (:func:`apply_look`).
        points: world points ``(n, 3)`` to place the plane under instead of ``objects``.
    """
    scene = scene or bpy.context.scene
    centre, extent, lowest = subject_bounds(objects, scene, points)
    height = lowest if z is None else float(z)
    edge = float(size) if size is not None else max(GROUND_SIZE_FACTOR * extent, 0.5)
    if edge <= 0:
        raise RenderError(f"ground plane size must be > 0 metres, got {size}")
    old = bpy.data.objects.get(GROUND_NAME)
    if old is not None:
        bpy.data.objects.remove(old, do_unlink=True)
    half = 0.5 * edge
    mesh = bpy.data.meshes.new(GROUND_NAME)
    mesh.from_pydata([(-half, -half, 0.0), (half, -half, 0.0), (half, half, 0.0), (-half, half, 0.0)], [],
                     [(0, 1, 2, 3)])
    mesh.update()
    assign_shared_material(mesh)
    plane = bpy.data.objects.new(GROUND_NAME, mesh)
    plane.display.show_shadows = False  # in Workbench it would shadow what lies under it (a map, a hanging cable)
    plane.location = (float(centre[0]), float(centre[1]), height)
    rgba = np.asarray(color, dtype=np.float64).reshape(-1)
    plane.color = [*[float(c) for c in rgba[:3]], float(rgba[3]) if rgba.size > 3 else 1.0]
    plane[GROUND_RGBA_PROPERTY] = list(plane.color)  # as asked: apply_look adapts it to the engine
    # Workbench's Attribute colour mode shows only colour attributes: the ground carries its colour as one too
    attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    attribute.data.foreach_set("color", list(plane.color) * 4)
    plane[MESH_COLORS_PROPERTY] = 0.0
    plane.is_shadow_catcher = bool(shadow_catcher)
    plane[GROUND_CATCHER_PROPERTY] = bool(shadow_catcher)
    scene.collection.objects.link(plane)
    return plane
