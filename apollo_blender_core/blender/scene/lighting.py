"""Lighting presets sized and aimed to the subject (:func:`add_lighting`); the placements come from
:func:`apollo_blender_core.planning.scene_geometry.light_placements` (pure).
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender.scene.object_bounds import subject_bounds
from apollo_blender_core.planning.scene_geometry import light_placements

LIGHT_PROPERTY = "apollo_light"


def add_lighting(preset: str = "studio", objects: Any = None, *, scene: Any | None = None,
                 replace: bool = True, points: ArrayLike | None = None) -> list[Any]:
    """Add a lighting preset sized and aimed to ``objects`` (default: every mesh); returns the light objects.

    Presets: ``studio`` (key, fill, rim area lights), ``soft`` (a large overhead area light + faint sun), ``sun``
    (one sun, crisp shadows), ``flat`` (no lights: world colour only). With ``replace`` earlier preset lights go.
    Workbench ignores lights (it has its own studio lighting); EEVEE and Cycles use them. ``points (n, 3)``:
    size and aim the rig to these world points instead of ``objects``.
    """
    scene = scene or bpy.context.scene
    centre, size, _ = subject_bounds(objects, scene, points)
    placements = light_placements(preset, centre, size)
    if replace:
        for obj in [o for o in scene.objects if o.get(LIGHT_PROPERTY)]:
            data = obj.data
            bpy.data.objects.remove(obj, do_unlink=True)
            if data is not None and data.users == 0:
                bpy.data.lights.remove(data)
    lights = []
    for spec, location, rotation_wxyz, power, light_size in placements:
        data = bpy.data.lights.new(f"{preset}_{spec.name}", spec.kind)
        data.color = spec.color
        data.energy = power
        if spec.kind == "AREA":
            data.shape = "DISK"
            data.size = light_size
        elif spec.kind == "SUN":
            data.angle = np.radians(3.0)
        obj = bpy.data.objects.new(f"{preset}_{spec.name}", data)
        obj.rotation_mode = "QUATERNION"
        obj.location = [float(v) for v in location]
        obj.rotation_quaternion = [float(v) for v in rotation_wxyz]
        obj[LIGHT_PROPERTY] = preset
        scene.collection.objects.link(obj)
        lights.append(obj)
    return lights
