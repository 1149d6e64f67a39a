"""The Blender layer: the only part of apollo_blender that imports ``bpy``.

It turns ready numpy arrays (joint channels per frame, primitive poses, visibility spans) into datablocks and
F-curves. Public names are resolved lazily, so ``import apollo_blender_core.blender`` costs nothing until a name
is used.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module (relative to this package) that defines it
_LAZY = {
    # robots
    "ChainBlender": "robot",
    # keyframing
    "keyframe_channel": "animation",
    "keyframe_channels": "animation",
    "keyframe_visibility": "animation",
    "keyframe_visibility_spans": "animation",
    "visibility_keys_for_spans": "animation",
    "fcurve_keys": "animation",
    # materials and colour
    "shared_material": "materials",
    "assign_shared_material": "materials",
    "set_object_color": "materials",
    "set_object_alpha": "materials",
    "keyframe_object_colors": "materials",
    # meshes
    "mesh_from_data": "mesh",
    "cached_mesh": "mesh",
    # version compatibility
    "fcurve_for": "compat",
    "find_fcurve": "compat",
    "engine_id": "compat",
    "set_engine": "compat",
    "set_video_output": "compat",
    "BLENDER_VERSION": "compat",
    # scene helpers (blender/scene.py)
    "clear_scene": "scene",
    "set_world_color": "scene",
    "frame_camera": "scene",
    "add_lighting": "scene",
    "add_ground_plane": "scene",
    "save_blend": "scene",
    "world_bounding_points": "scene",
    # rendering (blender/render.py)
    "render_still": "render",
    "render_animation": "render",
    "configure_render": "render",
    "available_engines": "render",
    "probe_engine": "render",
    # session replay (blender/replay.py)
    "build_replay_scene": "replay",
    "apply_scene_plan": "replay",
    # primitives (blender/primitives/)
    "BlenderLineSet": "primitives",
    "BlenderCubeSet": "primitives",
    "BlenderSphereSet": "primitives",
    "BlenderArrowSet": "primitives",
    "BlenderCylinderSet": "primitives",
    "BlenderTextSet": "primitives",
    "BlenderTriadSet": "primitives",
    "BlenderTrail": "primitives",
    "PrimitiveSet": "primitives",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'apollo_blender_core.blender' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
