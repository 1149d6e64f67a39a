"""The world: the background colour every engine shows and the ambient light EEVEE and Cycles take from it
(:func:`set_world_color`), and the paper look's white.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender import compat
from apollo_blender_core.errors import RenderError

PAPER_BACKGROUND_RGB = (1.0, 1.0, 1.0)
"""Linear RGB of the paper look's background (the world colour)."""
PAPER_AMBIENT = 0.4
"""Strength at which the paper look's white world lights the scene in EEVEE and Cycles (camera rays see it at 1:
white); with the lighting presets' powers an upward face shows about its own colour."""


def set_world_color(color: ArrayLike = (1.0, 1.0, 1.0), strength: float = 1.0, scene: Any | None = None) -> Any:
    """Background colour (linear RGB) for every engine, and ambient light of that colour times ``strength`` for
    EEVEE and Cycles; returns the world.

    Workbench draws ``world.color``. EEVEE and Cycles show the colour itself to camera rays (with the Standard view,
    :func:`apply_look`, white is white in the picture) and light the scene with it at ``strength`` (a Light Path
    node mixes the two Background shaders), so a light background need not flood the subject with light.
    """
    scene = scene or bpy.context.scene
    rgb = np.asarray(color, dtype=np.float64).reshape(-1)[:3]
    if rgb.size != 3 or not np.all(np.isfinite(rgb)) or strength < 0:
        raise RenderError(f"world colour must be linear RGB (3 numbers) and strength >= 0, got {color!r}, {strength}")
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = [float(c) for c in rgb]
    tree = compat.ensure_node_tree(world)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    path = nodes.new("ShaderNodeLightPath")
    lighting, seen = nodes.new("ShaderNodeBackground"), nodes.new("ShaderNodeBackground")
    for background, value in ((lighting, strength), (seen, 1.0)):
        background.inputs["Color"].default_value = (*[float(c) for c in rgb], 1.0)
        background.inputs["Strength"].default_value = float(value)
    mix = nodes.new("ShaderNodeMixShader")
    links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    links.new(lighting.outputs["Background"], mix.inputs[1])
    links.new(seen.outputs["Background"], mix.inputs[2])
    links.new(mix.outputs["Shader"], nodes.new("ShaderNodeOutputWorld").inputs["Surface"])
    for x, node in enumerate((path, lighting, mix)):
        node.location = (x * 250.0 - 500.0, 0.0)
    seen.location = (-250.0, -200.0)
    return world
