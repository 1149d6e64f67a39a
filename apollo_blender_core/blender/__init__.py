"""The Blender layer: the only part of apollo_blender that imports ``bpy``.

It turns ready numpy arrays (joint channels per frame, primitive poses, visibility spans) into datablocks and
F-curves. Public names are imported on first use (:mod:`apollo_blender_core.lazy_exports`), so
``import apollo_blender_core.blender`` costs nothing until a name is used; type checkers see them through the
``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from apollo_blender_core.blender.animation import (
        fcurve_keys,
        keyframe_channel,
        keyframe_channels,
        keyframe_visibility,
        keyframe_visibility_spans,
        visibility_keys_for_spans,
    )
    from apollo_blender_core.blender.compat import (
        BLENDER_VERSION,
        engine_id,
        fcurve_for,
        find_fcurve,
        set_engine,
        set_video_output,
    )
    from apollo_blender_core.blender.materials import (
        assign_shared_material,
        keyframe_object_colors,
        set_object_alpha,
        set_object_color,
        shared_material,
    )
    from apollo_blender_core.blender.mesh import cached_mesh, mesh_from_data
    from apollo_blender_core.blender.primitives import (
        BlenderArrowSet,
        BlenderCubeSet,
        BlenderCylinderSet,
        BlenderLineSet,
        BlenderSphereSet,
        BlenderTextSet,
        BlenderTrail,
        BlenderTriadSet,
        PrimitiveSet,
    )
    from apollo_blender_core.blender.render import (
        available_engines,
        configure_render,
        probe_engine,
        render_animation,
        render_still,
    )
    from apollo_blender_core.blender.replay_scene import apply_scene_plan, build_replay_scene
    from apollo_blender_core.blender.robot_objects import ChainBlender
    from apollo_blender_core.blender.scene import (
        add_ground_plane,
        add_lighting,
        clear_scene,
        frame_camera,
        save_blend,
        set_world_color,
        world_bounding_points,
    )

# public name -> module (relative to this package) that defines it
_LAZY = {
    # robots
    "ChainBlender": "robot_objects",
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
    # scene helpers (blender/scene/)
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
    # session replay (blender/replay_scene.py)
    "build_replay_scene": "replay_scene",
    "apply_scene_plan": "replay_scene",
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

__all__ = [
    "BLENDER_VERSION",
    "BlenderArrowSet",
    "BlenderCubeSet",
    "BlenderCylinderSet",
    "BlenderLineSet",
    "BlenderSphereSet",
    "BlenderTextSet",
    "BlenderTrail",
    "BlenderTriadSet",
    "ChainBlender",
    "PrimitiveSet",
    "add_ground_plane",
    "add_lighting",
    "apply_scene_plan",
    "assign_shared_material",
    "available_engines",
    "build_replay_scene",
    "cached_mesh",
    "clear_scene",
    "configure_render",
    "engine_id",
    "fcurve_for",
    "fcurve_keys",
    "find_fcurve",
    "frame_camera",
    "keyframe_channel",
    "keyframe_channels",
    "keyframe_object_colors",
    "keyframe_visibility",
    "keyframe_visibility_spans",
    "mesh_from_data",
    "probe_engine",
    "render_animation",
    "render_still",
    "save_blend",
    "set_engine",
    "set_object_alpha",
    "set_object_color",
    "set_video_output",
    "set_world_color",
    "shared_material",
    "visibility_keys_for_spans",
    "world_bounding_points",
]

if not TYPE_CHECKING:
    from apollo_blender_core.lazy_exports import lazy_getattr

    __getattr__, __dir__ = lazy_getattr(__name__, _LAZY)
