"""The building blocks of the Blender layer's Geometry Nodes groups: one group per name and file, with Geometry in
and out and typed inputs (:func:`node_group`), the nodes every group wires the same way (named attributes,
comparisons, deleting points, setting a material) and the one tube recipe (:func:`tube`).

Markers (:mod:`.markers`), world displays (:mod:`.displays.spans`) and the object-colour modifier
(:mod:`.attribute_colors`) build their groups from these. Input sockets are found by identifier
(:func:`socket`), since nodes such as Compare repeat names across data types; a modifier's inputs are keyed by
the identifier of the group's interface socket (:func:`input_identifier`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import bpy

TUBE_SECTIONS = 8
"""Vertices around each tube: the evaluated mesh holds this many per polyline point, centred on it."""


class GroupInput(NamedTuple):
    """An input of a node group besides Geometry: its name, socket type (``NodeSocketFloat``...), default value
    and, when not None, its smallest value."""

    name: str
    socket_type: str
    default: Any
    min_value: float | None = None


def node_group(name: str, inputs: Sequence[GroupInput], build: Callable[[Any, Any], Any]) -> Any:
    """The Geometry Nodes group ``name``, built once per file: inputs Geometry and ``inputs``, output Geometry, the
    socket that ``build(tree, group_input_node)`` returns. Its nodes are laid out left to right."""
    existing = bpy.data.node_groups.get(name)
    if existing is not None:
        return existing
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    for spec in inputs:
        item = tree.interface.new_socket(spec.name, in_out="INPUT", socket_type=spec.socket_type)
        item.default_value = spec.default
        if spec.min_value is not None:
            item.min_value = spec.min_value
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    group_in = tree.nodes.new("NodeGroupInput")
    made = build(tree, group_in)
    tree.links.new(made, tree.nodes.new("NodeGroupOutput").inputs["Geometry"])
    for x, node in enumerate(tree.nodes):
        node.location = (x * 200.0, 0.0)
    return tree


def socket(sockets: Any, identifier: str) -> Any:
    """The socket of ``sockets`` (a node's inputs or outputs) with ``identifier``."""
    for item in sockets:
        if item.identifier == identifier:
            return item
    raise KeyError(f"no socket {identifier!r}")


def input_identifier(tree: Any, name: str) -> str:
    """The identifier of the input ``name`` of the node group ``tree``, which keys that input on a modifier using
    the group (KeyError: it has none)."""
    for item in tree.interface.items_tree:
        if getattr(item, "in_out", None) == "INPUT" and item.name == name:
            return str(item.identifier)
    raise KeyError(f"node group {tree.name!r} has no input {name!r}")


def named_attribute(tree: Any, name: str, data_type: str) -> Any:
    """The ``Attribute`` output of a Named Attribute node reading ``name`` as ``data_type``."""
    node = tree.nodes.new("GeometryNodeInputNamedAttribute")
    node.data_type = data_type
    node.inputs["Name"].default_value = name
    return node.outputs["Attribute"]


def compare(tree: Any, data_type: str, operation: str, a: Any = None, b: Any = None) -> Any:
    """The ``Result`` of a Compare node of ``data_type`` (``INT``, ``FLOAT``) and ``operation``, its inputs A and
    B linked from the sockets ``a`` and ``b`` where given."""
    node = tree.nodes.new("FunctionNodeCompare")
    node.data_type = data_type
    node.operation = operation
    suffix = "_INT" if data_type == "INT" else ""
    for identifier, source in (("A" + suffix, a), ("B" + suffix, b)):
        if source is not None:
            tree.links.new(source, socket(node.inputs, identifier))
    return node.outputs["Result"]


def delete_points(tree: Any, geometry: Any, selection: Any) -> Any:
    """``geometry`` without the points where ``selection`` holds (and the edges and faces using them)."""
    node = tree.nodes.new("GeometryNodeDeleteGeometry")
    node.domain = "POINT"
    tree.links.new(geometry, node.inputs["Geometry"])
    tree.links.new(selection, node.inputs["Selection"])
    return node.outputs["Geometry"]


def shade_smooth(tree: Any, geometry: Any) -> Any:
    """``geometry`` shaded smooth."""
    node = tree.nodes.new("GeometryNodeSetShadeSmooth")
    tree.links.new(geometry, node.inputs[0])
    node.inputs["Shade Smooth"].default_value = True
    return node.outputs[0]


def set_material(tree: Any, geometry: Any, material: Any) -> Any:
    """``geometry`` with every face given ``material``."""
    node = tree.nodes.new("GeometryNodeSetMaterial")
    node.inputs["Material"].default_value = material
    tree.links.new(geometry, node.inputs["Geometry"])
    return node.outputs["Geometry"]


def tube(tree: Any, edges: Any, radius: Any) -> Any:
    """The edges of the mesh ``edges`` swept into smooth tubes of :data:`TUBE_SECTIONS` sides whose radius is the
    float socket ``radius``."""
    nodes, links = tree.nodes, tree.links
    to_curve = nodes.new("GeometryNodeMeshToCurve")
    links.new(edges, to_curve.inputs["Mesh"])
    circle = nodes.new("GeometryNodeCurvePrimitiveCircle")
    circle.inputs["Resolution"].default_value = TUBE_SECTIONS
    links.new(radius, circle.inputs["Radius"])
    to_mesh = nodes.new("GeometryNodeCurveToMesh")
    links.new(to_curve.outputs["Curve"], to_mesh.inputs["Curve"])
    links.new(circle.outputs["Curve"], to_mesh.inputs["Profile Curve"])
    return shade_smooth(tree, to_mesh.outputs["Mesh"])


def instances_realized(tree: Any, points: Any, instance: Any, *, scale: Any = None, rotation: Any = None) -> Any:
    """The geometry ``instance`` put on every point of ``points`` (scaled by the socket ``scale`` and turned by
    ``rotation`` where given), realised into one mesh."""
    nodes, links = tree.nodes, tree.links
    node = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(points, node.inputs["Points"])
    links.new(instance, node.inputs["Instance"])
    for name, source in (("Scale", scale), ("Rotation", rotation)):
        if source is not None:
            links.new(source, node.inputs[name])
    realize = nodes.new("GeometryNodeRealizeInstances")
    links.new(node.outputs["Instances"], realize.inputs["Geometry"])
    return realize.outputs["Geometry"]


def realized_after(tree: Any, made: Any, first: Any) -> Any:
    """``made`` realised after the one-vertex geometry ``first``, then without that vertex: the result keeps the
    active colour attribute of ``first``'s mesh, since realising keeps the first mesh's and deleting keeps it too
    (Workbench's *Attribute* mode shows that attribute)."""
    nodes, links = tree.nodes, tree.links
    instances = nodes.new("GeometryNodeGeometryToInstance")
    links.new(made, instances.inputs["Geometry"])  # a multi-input socket lists its last link first
    links.new(first, instances.inputs["Geometry"])
    realize = nodes.new("GeometryNodeRealizeInstances")
    links.new(instances.outputs["Instances"], realize.inputs["Geometry"])
    index = nodes.new("GeometryNodeInputIndex").outputs["Index"]
    return delete_points(tree, realize.outputs["Geometry"], compare(tree, "INT", "EQUAL", index))
