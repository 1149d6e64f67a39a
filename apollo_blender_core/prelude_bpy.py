"""The paper's Blender names: ``from apollo_blender_core.prelude_bpy import *`` (after ``prelude``).

Imports bpy (through :mod:`apollo_blender_core.blender`), so it only works in Blender's Python or with the bpy
wheel. Names from modules that are missing are simply not exported, so a partial install still imports.
"""

from __future__ import annotations

import importlib
from typing import Any

from apollo_blender_core.blender.robot import ChainBlender

_OPTIONAL = {
    "apollo_blender_core.blender.primitives": (
        "BlenderLineSet", "BlenderCubeSet", "BlenderSphereSet", "BlenderCylinderSet", "BlenderArrowSet",
        "BlenderTriadSet", "BlenderTextSet", "BlenderTrail",
    ),
    "apollo_blender_core.blender.scene": (
        "clear_scene", "set_world_color", "frame_camera", "add_lighting", "add_ground_plane", "save_blend",
    ),
    "apollo_blender_core.blender.render": ("render_still", "render_animation"),
    "apollo_blender_core.blender.animation": ("keyframe_channel", "keyframe_visibility_spans"),
    "apollo_blender_core.blender.materials": ("set_object_color", "set_object_alpha"),
    "apollo_blender_core.blender.displays": ("add_points", "add_polyline", "add_polylines", "add_arrows",
                                             "apply_displays"),
}

__all__ = ["ChainBlender"]


def _export_optional() -> None:
    namespace: dict[str, Any] = globals()
    for module_name, names in _OPTIONAL.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:  # a real import error inside the module: show it
                raise
            continue
        for name in names:
            if hasattr(module, name):
                namespace[name] = getattr(module, name)
                __all__.append(name)


_export_optional()
