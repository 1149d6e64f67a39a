"""The paper's Blender names: ``from apollo_blender_core.prelude_bpy import *`` (after ``prelude``).

Imports bpy (through :mod:`apollo_blender_core.blender`), so it only works in Blender's Python or with the bpy
wheel. Every name is imported by name, so a renamed function fails here, loudly, rather than leaving ``import *``.
"""

from __future__ import annotations

from apollo_blender_core.blender.animation import keyframe_channel, keyframe_visibility_spans
from apollo_blender_core.blender.displays import add_arrows, add_points, add_polyline, add_polylines, apply_displays
from apollo_blender_core.blender.materials import set_object_alpha, set_object_color
from apollo_blender_core.blender.primitives import (
    BlenderArrowSet,
    BlenderCubeSet,
    BlenderCylinderSet,
    BlenderLineSet,
    BlenderSphereSet,
    BlenderTextSet,
    BlenderTrail,
    BlenderTriadSet,
)
from apollo_blender_core.blender.render import render_animation, render_still
from apollo_blender_core.blender.robot_objects import ChainBlender
from apollo_blender_core.blender.scene import (
    add_ground_plane,
    add_lighting,
    clear_scene,
    frame_camera,
    save_blend,
    set_world_color,
)

__all__ = [
    "BlenderArrowSet",
    "BlenderCubeSet",
    "BlenderCylinderSet",
    "BlenderLineSet",
    "BlenderSphereSet",
    "BlenderTextSet",
    "BlenderTrail",
    "BlenderTriadSet",
    "ChainBlender",
    "add_arrows",
    "add_ground_plane",
    "add_lighting",
    "add_points",
    "add_polyline",
    "add_polylines",
    "apply_displays",
    "clear_scene",
    "frame_camera",
    "keyframe_channel",
    "keyframe_visibility_spans",
    "render_animation",
    "render_still",
    "save_blend",
    "set_object_alpha",
    "set_object_color",
    "set_world_color",
]
