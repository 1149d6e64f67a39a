"""What every display object shares: a mesh of world-space vertices tagged with the frames they are shown on, and
a Geometry Nodes modifier that keeps only the vertices shown on the scene's current frame.

Each vertex carries the integer point attributes ``apollo_start`` and ``apollo_end`` (shown on
``start <= frame < end``) and the colour ``apollo_color`` (linear RGBA, read by the shared material). The node
group deletes the other vertices (Scene Time node), then a kind turns the rest into points, tubes or arrows. The
scene needs no handler or driver: stills, videos and the viewport agree, and the ``.blend`` is self-contained.

Workbench's *Attribute* colour mode shows a mesh's active colour attribute, and geometry that Geometry Nodes build
anew (tubes, arrows, spheres) has none: :func:`keep_colour_names` realises the built mesh after one vertex of the
input mesh
(whose active colour attribute is ``apollo_color``), because realising keeps the first mesh's active colour, and
then deletes that vertex again (deleting keeps it too).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.blender.compat import set_edge_vertices, set_vertex_positions
from apollo_blender_core.blender.geometry_nodes import (
    GroupInput,
    compare,
    delete_points,
    input_identifier,
    named_attribute,
    node_group,
    realized_after,
    set_material,
)
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MESH_COLORS_PROPERTY, display_material
from apollo_blender_core.errors import ReplayError

START_ATTRIBUTE = "apollo_start"
END_ATTRIBUTE = "apollo_end"
MODIFIER_NAME = "apollo_display"
ALWAYS = (-(2**31), 2**31 - 1)  # the frame span of an element shown on every frame
DEFAULT_COLOR = (1.0, 1.0, 1.0, 1.0)


def per_vertex(values: ArrayLike | None, n: int, default: Any, dtype: Any, width: int, what: str) -> NDArray[Any]:
    """``values`` as (n, width) (one row for all, or one per vertex); ``default`` where None."""
    array = np.asarray(default if values is None else values, dtype=dtype)
    if width == 4 and array.shape[-1:] == (3,):
        array = np.concatenate([array, np.ones((*array.shape[:-1], 1), dtype)], axis=-1)  # opaque
    rows = array.reshape(-1, width) if array.size else array.reshape(0, width)
    if rows.shape[0] == 1:
        rows = np.repeat(rows, n, axis=0)
    if rows.shape[0] != n:
        raise ReplayError(f"{what}: expected one value or {n} (one per vertex), got shape {array.shape}")
    return np.ascontiguousarray(rows)


def span_mesh(name: str, positions: ArrayLike, start_frames: ArrayLike | None, end_frames: ArrayLike | None,
              colors: ArrayLike | None, edges: ArrayLike | None = None, *, into: Any = None) -> Any:
    """A mesh of ``positions`` (n, 3) metres with the span and colour attributes (and ``edges`` (e, 2)), written
    with one bulk copy per attribute; ``into``: an existing mesh of this layout to rewrite instead (it keeps its
    data-block, so Blender does not rebuild the scene's relations)."""
    points = np.asarray(positions, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ReplayError(f"{name}: points must have shape (n, 3), got {points.shape}")
    n = points.shape[0]
    pairs = np.ascontiguousarray(np.zeros((0, 2)) if edges is None else edges, dtype=np.int32).reshape(-1, 2)
    mesh = bpy.data.meshes.new(name) if into is None else into
    if len(mesh.vertices) != n or len(mesh.edges) != len(pairs) or len(mesh.polygons):
        mesh.clear_geometry()
        mesh.vertices.add(n)
        mesh.edges.add(len(pairs))
    set_vertex_positions(mesh, np.ascontiguousarray(points).reshape(-1))
    if len(pairs):
        set_edge_vertices(mesh, pairs.reshape(-1))
    for attribute, frames, default in ((START_ATTRIBUTE, start_frames, ALWAYS[0]),
                                       (END_ATTRIBUTE, end_frames, ALWAYS[1])):
        values = per_vertex(frames, n, default, np.int32, 1, f"{name} {attribute}")
        layer = mesh.attributes.get(attribute) or mesh.attributes.new(attribute, "INT", "POINT")
        layer.data.foreach_set("value", values.reshape(-1))
    rgba = per_vertex(colors, n, DEFAULT_COLOR, np.float32, 4, f"{name} colours")
    layer = mesh.color_attributes.get(COLOR_ATTRIBUTE) or mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR",
                                                                                     "POINT")
    layer.data.foreach_set("color", rgba.reshape(-1))
    mesh.color_attributes.active_color = layer
    mesh.color_attributes.render_color_index = mesh.color_attributes.find(COLOR_ATTRIBUTE)
    mesh.update()
    if not mesh.materials:
        mesh.materials.append(display_material())
    return mesh


def display_node_group(name: str, build: Callable[[Any, Any, Any], Any], radius_input: bool = False,
                       switches: Sequence[str] = ()) -> Any:
    """The node group ``name`` (built once per file): Geometry (+ Radius, + a boolean input per name of
    ``switches``, off by default) -> the shown vertices, made into geometry by
    ``build(tree, shown_geometry_socket, group_input)`` (returns its output socket), with the display material."""
    inputs = [GroupInput("Radius", "NodeSocketFloat", 0.005, 0.0)] if radius_input else []
    inputs += [GroupInput(switch, "NodeSocketBool", False) for switch in switches]

    def shown(tree: Any, group_in: Any) -> Any:
        time = tree.nodes.new("GeometryNodeInputSceneTime").outputs["Frame"]
        hidden = tree.nodes.new("FunctionNodeBooleanMath")
        hidden.operation = "OR"
        for attribute, operation, slot in ((START_ATTRIBUTE, "LESS_THAN", 0), (END_ATTRIBUTE, "GREATER_EQUAL", 1)):
            span = named_attribute(tree, attribute, "INT")
            tree.links.new(compare(tree, "FLOAT", operation, time, span), hidden.inputs[slot])
        made = build(tree, delete_points(tree, group_in.outputs["Geometry"], hidden.outputs["Boolean"]), group_in)
        return set_material(tree, made, display_material())

    return node_group(name, inputs, shown)


def keep_colour_names(tree: Any, group_in: Any, made: Any) -> Any:
    """The mesh ``made`` (a socket of ``tree``) realised after the first vertex of the group's input mesh, so that
    it keeps the input's active colour attribute, then without that vertex (see the module's docstring)."""
    index = tree.nodes.new("GeometryNodeInputIndex").outputs["Index"]
    carrier = delete_points(tree, group_in.outputs["Geometry"], compare(tree, "INT", "GREATER_THAN", index))
    return realized_after(tree, made, carrier)


def display_object(name: str, mesh: Any, tree: Any, collection: Any | None, radius_m: float | None = None) -> Any:
    """An object of ``mesh`` in ``collection`` (the scene's when None) with the display modifier of ``tree``."""
    obj = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(obj)
    obj.modifiers.new(MODIFIER_NAME, "NODES")
    set_display_look(obj, tree, radius_m)
    obj[MESH_COLORS_PROPERTY] = 1.0  # colours come from the vertices
    obj.color = (1.0, 1.0, 1.0, 1.0)
    return obj


def set_display_look(obj: Any, tree: Any, radius_m: float | None = None) -> None:
    """Give the display modifier of ``obj`` the node group ``tree`` and its Radius input ``radius_m`` (when
    given), setting only what differs (a live view calls this on every update)."""
    modifier = obj.modifiers[MODIFIER_NAME]
    if modifier.node_group != tree:
        modifier.node_group = tree
    if radius_m is not None:
        set_display_input(obj, "Radius", float(radius_m))


def set_display_input(obj: Any, name: str, value: float | bool) -> bool:
    """Set the input ``name`` of ``obj``'s display modifier to ``value`` when it has one and it differs; returns
    whether the modifier has that input."""
    modifier = obj.modifiers.get(MODIFIER_NAME)
    tree = None if modifier is None else modifier.node_group
    if tree is None:
        return False
    try:
        identifier = input_identifier(tree, name)
    except KeyError:
        return False
    if modifier.get(identifier) != value:
        modifier[identifier] = value
        obj.update_tag()  # a modifier input set from Python does not tag the object
    return True
