"""One shared material for everything apollo_blender draws; colour and alpha live on each object.

The material reads the object's colour and alpha (``obj.color`` through an Object Info node) and, where the
object's custom property ``apollo_mesh_colors`` is 1, multiplies them by the mesh's colour attribute
``apollo_color`` (per-vertex RGBA from the mesh file) divided by the mesh's mean colour (mesh property
``apollo_color_mean_offset``, when set). Objects showing mesh colours carry that mean as ``obj.color``. Copies,
linked duplicates and primitives need no material of their own, and colour/alpha animation is plain keys on
``obj.color``.

What each engine shows:

- Cycles and EEVEE: the material above (mesh colours or the object's colour, Principled alpha; EEVEE blends front
  faces only).
- Workbench: it has no per-object choice between a colour attribute and ``obj.color``. Its colour type is per
  scene: ``'OBJECT'`` shows ``obj.color`` with alpha (mesh-coloured objects: their mean colour); ``'VERTEX'`` (the
  UI's *Attribute*) shows each mesh's active colour attribute, opaque, and the material's viewport colour on meshes
  without one. :func:`~apollo_blender_core.blender.scene.apply_look` picks ``'VERTEX'`` and gives every object
  coloured through ``obj.color`` a modifier that writes it into the attribute
  (:mod:`apollo_blender_core.blender.attribute_colors`), unless a visible object is translucent.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.animation import keyframe_channel
from apollo_blender_core.errors import ReplayError

SHARED_MATERIAL_NAME = "apollo_shared"
DISPLAY_MATERIAL_NAME = "apollo_display"
"""The shared material's matte twin, for world displays (points, lines, arrows): a specular highlight on a sphere a
few pixels wide shows as a white centre in a coloured ring, so data shows its colour alone."""
COLOR_ATTRIBUTE = "apollo_color"
"""Name of the per-vertex colour attribute (``FLOAT_COLOR`` on points) the shared material multiplies in."""
MESH_COLORS_PROPERTY = "apollo_mesh_colors"
"""Object custom property: 1.0 uses the mesh's colour attribute, 0.0 (or absent) uses ``obj.color`` alone."""
MEAN_OFFSET_PROPERTY = "apollo_color_mean_offset"
"""Mesh custom property: the mean RGB of its colour attribute minus 1 (absent = 0: no normalisation). The material
divides the attribute by this mean, so an object coloured with the mean shows the exact mesh colours in Cycles and
EEVEE and the mean colour in Workbench (which only reads ``obj.color``)."""
WORKBENCH_FALLBACK_RGBA = (0.05, 0.05, 0.05, 1.0)
"""The materials' viewport colour: what Workbench's *Attribute* mode shows for objects that carry no colour attribute
(text and curves), the default colour of text labels."""
FADE_PROPERTY = "apollo_fade"
"""Object custom property ``[r, g, b, alpha, mesh_colors]``: a translucent object that Workbench draws as a fade
instead (opaque, its colour mixed with the world's by its alpha; :func:`~.scene.engine_looks.apply_look`), so that
one faded object does not turn the whole picture to Workbench's flat, colour-attribute-free transparency. EEVEE and
Cycles get the colour, alpha and mesh-colour flag back as they are."""
MATERIAL_MARKER = "apollo_shared_material_version"
"""Custom property of the shared and display materials: the version of their node tree."""
_VERSION = 3


def shared_material() -> Any:
    """The shared material of the current file, created on first use (one per ``.blend``)."""
    return _material(SHARED_MATERIAL_NAME, matte=False)


def display_material() -> Any:
    """The matte material of world displays (see :data:`DISPLAY_MATERIAL_NAME`), created on first use."""
    return _material(DISPLAY_MATERIAL_NAME, matte=True)


def _material(name: str, *, matte: bool) -> Any:
    material = bpy.data.materials.get(name)
    if material is not None and material.get(MATERIAL_MARKER) == _VERSION:
        return material
    if material is None:
        material = bpy.data.materials.new(name)
    _build_nodes(material, matte)
    material[MATERIAL_MARKER] = _VERSION
    return material


def _build_nodes(material: Any, matte: bool) -> None:
    tree = compat.ensure_node_tree(material)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    output = nodes.new("ShaderNodeOutputMaterial")
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    info = nodes.new("ShaderNodeObjectInfo")
    mesh_color = nodes.new("ShaderNodeAttribute")
    mesh_color.attribute_type = "GEOMETRY"
    mesh_color.attribute_name = COLOR_ATTRIBUTE
    use_mesh = nodes.new("ShaderNodeAttribute")
    use_mesh.attribute_type = "OBJECT"
    use_mesh.attribute_name = MESH_COLORS_PROPERTY
    mean_offset = nodes.new("ShaderNodeAttribute")  # found on the object's data (the mesh)
    mean_offset.attribute_type = "OBJECT"
    mean_offset.attribute_name = MEAN_OFFSET_PROPERTY
    mean = nodes.new("ShaderNodeVectorMath")
    mean.operation = "ADD"
    _socket(mean, "Vector_001").default_value = (1.0, 1.0, 1.0)
    normalised = nodes.new("ShaderNodeVectorMath")
    normalised.operation = "DIVIDE"
    # colour = obj.rgb * mix(1, mesh.rgb / mean, use_mesh): Mix MULTIPLY gives A*(1-f) + A*B*f
    color_mix = nodes.new("ShaderNodeMix")
    color_mix.data_type = "RGBA"
    color_mix.blend_type = "MULTIPLY"
    alpha_mix = nodes.new("ShaderNodeMix")
    alpha_mix.data_type = "FLOAT"
    _socket(alpha_mix, "A_Float").default_value = 1.0
    alpha = nodes.new("ShaderNodeMath")
    alpha.operation = "MULTIPLY"

    links.new(_socket(use_mesh, "Fac", outputs=True), _socket(color_mix, "Factor_Float"))
    links.new(_socket(info, "Color", outputs=True), _socket(color_mix, "A_Color"))
    links.new(_socket(mean_offset, "Vector", outputs=True), _socket(mean, "Vector"))
    links.new(_socket(mesh_color, "Color", outputs=True), _socket(normalised, "Vector"))
    links.new(_socket(mean, "Vector", outputs=True), _socket(normalised, "Vector_001"))
    links.new(_socket(normalised, "Vector", outputs=True), _socket(color_mix, "B_Color"))
    links.new(_socket(use_mesh, "Fac", outputs=True), _socket(alpha_mix, "Factor_Float"))
    links.new(_socket(mesh_color, "Alpha", outputs=True), _socket(alpha_mix, "B_Float"))
    links.new(_socket(alpha_mix, "Result_Float", outputs=True), alpha.inputs[0])
    links.new(_socket(info, "Alpha", outputs=True), alpha.inputs[1])
    links.new(_socket(color_mix, "Result_Color", outputs=True), bsdf.inputs["Base Color"])
    links.new(alpha.outputs["Value"], bsdf.inputs["Alpha"])
    bsdf.inputs["Roughness"].default_value = 1.0 if matte else 0.5
    if matte:
        bsdf.inputs["Specular IOR Level"].default_value = 0.0
    links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    for x, column in enumerate(((use_mesh, mesh_color, mean_offset), (info, mean), (normalised,),
                                 (color_mix, alpha_mix), (alpha,), (bsdf,), (output,))):
        for y, node in enumerate(column):
            node.location = (x * 220.0 - 800.0, -y * 220.0)
    compat.configure_material_transparency(material)
    material.diffuse_color = WORKBENCH_FALLBACK_RGBA


def _socket(node: Any, identifier: str, outputs: bool = False) -> Any:
    """A node socket by its identifier (names repeat on the Mix node; identifiers do not)."""
    for sock in node.outputs if outputs else node.inputs:
        if sock.identifier == identifier:
            return sock
    raise KeyError(f"{node.bl_idname} has no socket {identifier!r}")


def assign_shared_material(mesh: Any) -> Any:
    """Give ``mesh`` (a ``bpy.types.Mesh``) the shared material as its only material; returns the material."""
    material = shared_material()
    if len(mesh.materials) != 1 or mesh.materials[0] != material:
        mesh.materials.clear()
        mesh.materials.append(material)
    return material


def _rgba(color: ArrayLike, what: str) -> np.ndarray:
    rgba = np.asarray(color, dtype=np.float64).reshape(-1)
    if rgba.size not in (3, 4) or not np.all(np.isfinite(rgba)):
        raise ReplayError(f"{what}: colour must be 3 or 4 finite numbers (linear RGB[A] in 0..1), got {color!r}")
    return rgba


def set_object_color(obj: Any, color: ArrayLike, *, frame: float | None = None,
                     use_mesh_colors: bool = False) -> None:
    """Set ``obj``'s colour (linear RGB or RGBA, 0..1); with ``frame`` also key it there.

    A colour replaces the mesh's own colours unless ``use_mesh_colors`` (then it tints them). Without alpha the
    current alpha is kept.
    """
    rgba = _rgba(color, f"colour of {obj.name}")
    values = list(obj.color)
    values[: rgba.size] = [float(v) for v in rgba]
    obj.color = values
    obj[MESH_COLORS_PROPERTY] = 1.0 if use_mesh_colors else 0.0
    if frame is not None:
        for index in range(rgba.size):
            keyframe_channel(obj, "color", index, [frame], [values[index]])
        keyframe_channel(obj, f'["{MESH_COLORS_PROPERTY}"]', 0, [frame], [obj[MESH_COLORS_PROPERTY]],
                         interpolation="CONSTANT")


def set_object_alpha(obj: Any, alpha: float, *, frame: float | None = None) -> None:
    """Set ``obj``'s alpha (0 transparent .. 1 opaque); with ``frame`` also key it there."""
    value = float(alpha)
    if not np.isfinite(value) or not 0.0 <= value <= 1.0:
        raise ReplayError(f"alpha of {obj.name}: must be within 0..1, got {alpha!r}")
    color = list(obj.color)
    color[3] = value
    obj.color = color
    if frame is not None:
        keyframe_channel(obj, "color", 3, [frame], [value])


def set_object_fade(obj: Any) -> None:
    """Mark ``obj`` (its colour, alpha and mesh-colour flag as they are now) to be drawn faded in Workbench (see
    :data:`FADE_PROPERTY`)."""
    obj[FADE_PROPERTY] = [*(float(v) for v in obj.color), float(obj.get(MESH_COLORS_PROPERTY, 0.0))]


def keyframe_object_colors(obj: Any, frames: ArrayLike, rgba: ArrayLike, *, interpolation: str = "LINEAR") -> None:
    """Key ``obj.color`` over many frames at once: ``rgba`` is (n, 3) or (n, 4) linear colours."""
    colors = np.asarray(rgba, dtype=np.float64)
    if colors.ndim != 2 or colors.shape[1] not in (3, 4):
        raise ReplayError(f"colours of {obj.name}: expected (n, 3) or (n, 4), got shape {colors.shape}")
    for index in range(colors.shape[1]):
        keyframe_channel(obj, "color", index, frames, colors[:, index], interpolation=interpolation)
