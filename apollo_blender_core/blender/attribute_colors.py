"""Every object's colour as a colour attribute, for Workbench's *Attribute* colour mode.

Workbench picks one colour source per scene (``scene.display.shading.color_type``). Its *Attribute* mode
(``'VERTEX'``) shows the active colour attribute of each evaluated mesh, and it is the only mode that shows
per-point colours (clouds, scans, meshes coloured per vertex), so the paper look uses it wherever some object has
such colours (:func:`shows_attribute_colors`) and brings every other colour there too:

- world displays write their per-vertex colours into ``apollo_color`` (:mod:`.displays.spans`);
- maps and images are meshes of cells coloured per face corner (:mod:`.displays.maps`);
- an object coloured through ``obj.color`` (robot links, markers, primitives, the ground) gets the modifier
  :data:`OBJECT_COLOR_MODIFIER`, whose ``Color`` input is driven by ``obj.color`` (keys on ``obj.color`` still
  animate it, and copies sharing one mesh keep their own colours) and written into ``apollo_color``; its
  ``Use Object Color`` input is driven by ``1 - obj["apollo_mesh_colors"]``, so an object showing its mesh's own
  colours keeps them.

Geometry that Geometry Nodes build anew has no active colour attribute, and Workbench then draws it black. The
modifier realises the object's geometry after the one vertex of the mesh ``apollo_color_names`` (read through an
Object Info node), whose active colour attribute is ``apollo_color``, because realising keeps the first mesh's
active colour, and then deletes that vertex again (deleting keeps it too). Cycles and EEVEE read ``apollo_color``
only where the shared material is told to (``apollo_mesh_colors``), so the modifier changes nothing they show.

Workbench's *Attribute* mode is opaque: alpha comes from the material, not from the attribute or the object. So
that a translucent object keeps its look there, the modifier can fade it (:func:`fade_object_colors`): its
``Fade`` input on, it writes the colour mixed with ``Background`` (the world's colour) by the object's alpha, the
rule Workbench figures use for faded ghosts.
"""

from __future__ import annotations

from typing import Any

import bpy

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.displays.spans import MODIFIER_NAME as DISPLAY_MODIFIER
from apollo_blender_core.blender.geometry_nodes import (
    GroupInput,
    input_identifier,
    named_attribute,
    node_group,
    realized_after,
    socket,
)
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MATERIAL_MARKER, MESH_COLORS_PROPERTY

OBJECT_COLOR_MODIFIER = "apollo_object_color"
"""Name of the modifier (and its node group) that writes ``obj.color`` into the colour attribute."""
COLOR_NAMES = "apollo_color_names"
"""Name of the one-vertex mesh and object whose active colour attribute the modifier's output keeps."""
COLOR_INPUT = "Color"
USE_OBJECT_COLOR_INPUT = "Use Object Color"
FADE_INPUT = "Fade"
BACKGROUND_INPUT = "Background"


def color_names_object() -> Any:
    """The object holding the one-vertex mesh whose active colour attribute is ``apollo_color`` (not linked to
    any scene), created on first use."""
    obj = bpy.data.objects.get(COLOR_NAMES)
    if obj is not None and obj.type == "MESH" and COLOR_ATTRIBUTE in obj.data.color_attributes:
        return obj
    mesh = bpy.data.meshes.new(COLOR_NAMES)
    mesh.vertices.add(1)
    attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    mesh.color_attributes.active_color = attribute
    mesh.color_attributes.render_color_index = mesh.color_attributes.find(COLOR_ATTRIBUTE)
    return bpy.data.objects.new(COLOR_NAMES, mesh)


def object_color_group() -> Any:
    """The node group of :data:`OBJECT_COLOR_MODIFIER` (built once per file)."""
    inputs = [GroupInput(COLOR_INPUT, "NodeSocketColor", (1.0, 1.0, 1.0, 1.0)),
              GroupInput(USE_OBJECT_COLOR_INPUT, "NodeSocketFloat", 1.0),
              GroupInput(FADE_INPUT, "NodeSocketFloat", 0.0),
              GroupInput(BACKGROUND_INPUT, "NodeSocketColor", (1.0, 1.0, 1.0, 1.0))]

    def mix(tree: Any, data_type: str, factor: Any, a: Any, b: Any) -> Any:
        node = tree.nodes.new("ShaderNodeMix")
        node.data_type = data_type
        kind = "Color" if data_type == "RGBA" else "Float"
        tree.links.new(factor, socket(node.inputs, "Factor_Float"))
        for name, value in (("A", a), ("B", b)):
            if isinstance(value, float):
                socket(node.inputs, f"{name}_{kind}").default_value = value
            else:
                tree.links.new(value, socket(node.inputs, f"{name}_{kind}"))
        return socket(node.outputs, f"Result_{kind}")

    def build(tree: Any, group_in: Any) -> Any:
        nodes, links = tree.nodes, tree.links
        # the object's colour where Use Object Color is on, else the geometry's own colour attribute
        own = named_attribute(tree, COLOR_ATTRIBUTE, "FLOAT_COLOR")
        color = mix(tree, "RGBA", group_in.outputs[USE_OBJECT_COLOR_INPUT], own, group_in.outputs[COLOR_INPUT])
        # faded: that colour over the background by the object's alpha (1 - Fade * (1 - alpha))
        alpha = nodes.new("FunctionNodeSeparateColor")
        links.new(group_in.outputs[COLOR_INPUT], alpha.inputs["Color"])
        opacity = mix(tree, "FLOAT", group_in.outputs[FADE_INPUT], 1.0, alpha.outputs["Alpha"])
        shown = mix(tree, "RGBA", opacity, group_in.outputs[BACKGROUND_INPUT], color)
        store = nodes.new("GeometryNodeStoreNamedAttribute")
        store.data_type = "FLOAT_COLOR"
        store.domain = "POINT"
        store.inputs["Name"].default_value = COLOR_ATTRIBUTE
        links.new(group_in.outputs["Geometry"], store.inputs["Geometry"])
        links.new(shown, store.inputs["Value"])
        names = nodes.new("GeometryNodeObjectInfo")
        names.inputs["Object"].default_value = color_names_object()
        return realized_after(tree, store.outputs["Geometry"], names.outputs["Geometry"])

    return node_group(OBJECT_COLOR_MODIFIER, inputs, build)


def shows_attribute_colors(obj: Any) -> bool:
    """Whether ``obj`` shows colours of its own that only Workbench's *Attribute* mode shows: a world display
    (per point), a mesh shown with its colour attribute (per vertex: mesh files, markers with per-point colours) or
    a mesh of another material that carries one (map and image cells)."""
    if obj.type != "MESH" or COLOR_ATTRIBUTE not in obj.data.color_attributes:
        return False
    own = [m for m in obj.data.materials if m is not None]
    return (obj.modifiers.get(DISPLAY_MODIFIER) is not None or obj.get(MESH_COLORS_PROPERTY, 0.0) > 0.5
            or (bool(own) and not any(m.get(MATERIAL_MARKER) for m in own)))


def shows_object_color(obj: Any) -> bool:
    """Whether ``obj`` is a mesh object coloured by the shared materials (or by no material) that Workbench's
    *Attribute* mode needs the modifier for: one showing ``obj.color`` (now or at some key), or one whose geometry
    modifiers build anew (world displays carry their colours through already)."""
    if obj.type != "MESH" or any(obj.modifiers.get(name) is not None
                                 for name in (OBJECT_COLOR_MODIFIER, DISPLAY_MODIFIER)):
        return False
    own = [m for m in obj.data.materials if m is not None]
    if own and not any(m.get(MATERIAL_MARKER) for m in own):  # the user's material: Workbench shows its colour
        return False
    keyed = compat.find_fcurve(obj, f'["{MESH_COLORS_PROPERTY}"]', 0) is not None
    return keyed or obj.get(MESH_COLORS_PROPERTY, 0.0) < 0.5 or len(obj.modifiers) > 0


def add_object_color_modifier(obj: Any) -> Any:
    """Give ``obj`` the modifier :data:`OBJECT_COLOR_MODIFIER` (last in its stack) with its inputs driven by
    ``obj.color`` and ``obj["apollo_mesh_colors"]``; returns the modifier."""
    tree = object_color_group()
    modifier = obj.modifiers.new(OBJECT_COLOR_MODIFIER, "NODES")
    modifier.node_group = tree
    color = input_identifier(tree, COLOR_INPUT)
    for index in range(4):
        _drive(obj, f'modifiers["{OBJECT_COLOR_MODIFIER}"]["{color}"]', index, f"color[{index}]", "AVERAGE")
    if MESH_COLORS_PROPERTY not in obj:
        obj[MESH_COLORS_PROPERTY] = 0.0
    use = input_identifier(tree, USE_OBJECT_COLOR_INPUT)
    _drive(obj, f'modifiers["{OBJECT_COLOR_MODIFIER}"]["{use}"]', -1, f'["{MESH_COLORS_PROPERTY}"]', "SCRIPTED",
           expression="1 - mesh_colors")
    return modifier


def _drive(obj: Any, path: str, index: int, source: str, kind: str, expression: str = "") -> None:
    """A driver on ``obj``'s ``path[index]`` reading ``obj``'s own ``source`` (a simple expression: no Python)."""
    fcurve = obj.driver_add(path, index) if index >= 0 else obj.driver_add(path)
    driver = fcurve.driver
    driver.type = kind
    variable = driver.variables.new()
    variable.name = "mesh_colors" if expression else "value"
    variable.type = "SINGLE_PROP"
    variable.targets[0].id_type = "OBJECT"
    variable.targets[0].id = obj
    variable.targets[0].data_path = source
    if expression:
        driver.expression = expression


def show_object_colors(scene: Any) -> int:
    """Give every mesh object of ``scene`` that needs it the object-colour modifier (see the module's docstring);
    returns how many got one."""
    chosen = [obj for obj in scene.objects if shows_object_color(obj)]
    for obj in chosen:
        add_object_color_modifier(obj)
    return len(chosen)


def fade_object_colors(scene: Any, background: Any | None) -> None:
    """Fade every object of ``scene`` with the object-colour modifier by its alpha over ``background`` (RGB: the
    world's colour), or, with None, show its colour as it is (EEVEE and Cycles, which draw alpha themselves)."""
    tree = bpy.data.node_groups.get(OBJECT_COLOR_MODIFIER)
    if tree is None:
        return
    fade, back = input_identifier(tree, FADE_INPUT), input_identifier(tree, BACKGROUND_INPUT)
    for obj in scene.objects:
        modifier = obj.modifiers.get(OBJECT_COLOR_MODIFIER)
        if modifier is None:
            continue
        modifier[fade] = 0.0 if background is None else 1.0
        if background is not None:
            modifier[back] = [*(float(c) for c in list(background)[:3]), 1.0]
