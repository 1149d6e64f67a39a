"""The Blender objects of one marker kind: the Geometry Nodes group of each Geometry Nodes kind
(:func:`marker_node_group`) and the mesh of its geometries (:func:`geometries_mesh`), view-facing text and mesh
resources; :func:`marker_object` makes the object of one geometry, as replay builds it for its kind."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.blender import geometry_nodes as gn
from apollo_blender_core.blender.compat import set_corner_vertices, set_edge_vertices, set_vertex_positions
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MESH_COLORS_PROPERTY, shared_material
from apollo_blender_core.blender.primitives.curves import FACE_CAMERA_CONSTRAINT
from apollo_blender_core.planning.markers import MarkerGeometries, MarkerGeometry

VERSION_ATTRIBUTE = "apollo_version"
MODIFIER_NAME = "apollo_marker"
NODE_GROUP_PREFIX = "apollo_marker_"
GN_KINDS = ("cubes", "spheres", "cylinders", "lines", "triangles")

# resolve a mesh_resource URI to a local file (None: cannot)
ResourceResolver = Callable[[str], "Path | None"]


def marker_node_group(kind: str) -> Any:
    """The shared Geometry Nodes group of one kind (built once per file): Geometry, Version, Scale -> Geometry."""
    inputs = [gn.GroupInput("Version", "NodeSocketInt", 0),
              gn.GroupInput("Scale", "NodeSocketVector", (1.0, 1.0, 1.0))]

    def build(tree: Any, group_in: Any) -> Any:
        nodes, links = tree.nodes, tree.links
        other = gn.compare(tree, "INT", "NOT_EQUAL", gn.named_attribute(tree, VERSION_ATTRIBUTE, "INT"),
                        group_in.outputs["Version"])
        current = gn.delete_points(tree, group_in.outputs["Geometry"], other)
        if kind in ("cubes", "spheres", "cylinders"):
            if kind == "cubes":
                unit = nodes.new("GeometryNodeMeshCube")
                unit.inputs["Size"].default_value = (1.0, 1.0, 1.0)
            elif kind == "spheres":
                unit = nodes.new("GeometryNodeMeshUVSphere")
                unit.inputs["Radius"].default_value = 0.5
                unit.inputs["Segments"].default_value = 24
                unit.inputs["Rings"].default_value = 12
            else:
                unit = nodes.new("GeometryNodeMeshCylinder")
                unit.inputs["Radius"].default_value = 0.5
                unit.inputs["Depth"].default_value = 1.0
                unit.inputs["Vertices"].default_value = 24
            current = gn.instances_realized(tree, current, unit.outputs["Mesh"], scale=group_in.outputs["Scale"])
            if kind != "cubes":
                current = gn.shade_smooth(tree, current)
        elif kind == "lines":
            # a tube of diameter scale.x: the profile circle's radius is half the keyed width (Curve to Mesh has no
            # Scale input before Blender 4.5)
            split = nodes.new("ShaderNodeSeparateXYZ")
            links.new(group_in.outputs["Scale"], split.inputs["Vector"])
            half = nodes.new("ShaderNodeMath")
            half.operation = "MULTIPLY"
            links.new(split.outputs["X"], half.inputs[0])
            half.inputs[1].default_value = 0.5
            current = gn.tube(tree, current, half.outputs["Value"])
        return gn.set_material(tree, current, shared_material())

    return gn.node_group(NODE_GROUP_PREFIX + kind, inputs, build)


def geometries_mesh(kind: str, table: MarkerGeometries, name: str) -> Any:
    """The mesh of a Geometry Nodes kind holding every geometry of ``table`` (points, and the edges of ``lines``
    or the faces of ``triangles``), each vertex tagged with its geometry index (``apollo_version``)."""
    n = table.points.shape[0]
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(n)
    set_vertex_positions(mesh, np.ascontiguousarray(table.points, dtype=np.float32).reshape(-1))
    if kind == "lines":
        edges = table.mesh_edges()
        mesh.edges.add(len(edges))
        set_edge_vertices(mesh, np.ascontiguousarray(edges, dtype=np.int32).reshape(-1))
    elif kind == "triangles":
        faces = table.mesh_faces()
        mesh.loops.add(3 * len(faces))
        set_corner_vertices(mesh, np.ascontiguousarray(faces, dtype=np.int32).reshape(-1))
        mesh.polygons.add(len(faces))
        mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * len(faces), 3, dtype=np.int32))
    mesh.update(calc_edges=kind == "triangles")
    attribute = mesh.attributes.new(VERSION_ATTRIBUTE, "INT", "POINT")
    attribute.data.foreach_set("value", table.vertex_geometry())
    if table.colors is not None:
        color_attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
        color_attribute.data.foreach_set("color", np.ascontiguousarray(table.colors, dtype=np.float32).reshape(-1))
    mesh.materials.append(shared_material())
    return mesh


def gn_marker_object(kind: str, mesh: Any, name: str) -> Any:
    """An object of ``mesh`` (from :func:`geometries_mesh`) with the marker modifier of its kind."""
    obj = bpy.data.objects.new(name, mesh)
    modifier = obj.modifiers.new(MODIFIER_NAME, "NODES")
    modifier.node_group = marker_node_group(kind)
    obj[MESH_COLORS_PROPERTY] = 1.0 if mesh.color_attributes.get(COLOR_ATTRIBUTE) is not None else 0.0
    return obj


def marker_input(obj: Any, name: str) -> str:
    """The identifier of the marker modifier's input ``name`` (``Version``, ``Scale``) on ``obj``."""
    return gn.input_identifier(obj.modifiers[MODIFIER_NAME].node_group, name)


def object_scale(kind: str, scale: NDArray[Any]) -> NDArray[Any]:
    """(..., 3) the object scale of a ``text`` (its height ``scale.z`` on every axis) or ``mesh`` marker."""
    return np.repeat(scale[..., 2:3], 3, axis=-1) if kind == "text" else scale


def marker_object(kind: str, geometry: MarkerGeometry, name: str, *, resolve_resource: ResourceResolver | None = None,
                  problems: list[str] | None = None) -> Any:
    """ONE marker geometry as the object replay builds for its kind (not linked, not keyed; None when a mesh
    resource cannot be loaded, reported in ``problems``): Geometry Nodes kinds show it as version 0."""
    if kind in GN_KINDS:
        return gn_marker_object(kind, geometries_mesh(kind, MarkerGeometries.from_list([geometry]), name), name)
    if kind == "text":
        obj = text_object(name, geometry.text)
    else:
        obj = mesh_resource_object(name, geometry.mesh_resource, resolve_resource,
                                   problems if problems is not None else [], name)
    if obj is not None:
        obj[MESH_COLORS_PROPERTY] = 0.0
    return obj


def text_object(name: str, text: str) -> Any:
    """A view-facing text object of height 1 (the object scale gives the marker's height)."""
    curve = bpy.data.curves.new(name, "FONT")
    curve.body = text or " "
    curve.size = 1.0  # the keyed object scale is scale.z, the text height
    curve.align_x = "CENTER"
    curve.align_y = "CENTER"
    curve.materials.append(shared_material())
    obj = bpy.data.objects.new(name, curve)
    obj.display.show_shadows = False  # a label casts no shadow on the ground (Workbench; then EEVEE and Cycles)
    obj.visible_shadow = False
    # view facing: copy the camera's rotation; scene.frame_camera retargets this constraint to the scene camera
    constraint = obj.constraints.new("COPY_ROTATION")
    constraint.name = FACE_CAMERA_CONSTRAINT
    constraint.target = bpy.context.scene.camera
    return obj


def mesh_resource_object(name: str, uri: str, resolve: ResourceResolver | None, problems: list[str],
                         what: str) -> Any:
    """An object of the mesh file ``uri`` names (loaded once per file); None, reported in ``problems`` (``what``
    names the marker), when it cannot be found or read."""
    from apollo_blender_core.blender.mesh import cached_mesh
    from apollo_blender_core.model.mesh_files import load_mesh

    path = resolve(uri) if resolve is not None else _default_resolve(uri)
    if path is None or not Path(path).is_file():
        message = (f"MESH_RESOURCE {uri!r} ({what}) cannot be found; pass --package-path "
                   "pkg=dir or record the mesh as a session asset. Skipped")
        if message not in problems:
            problems.append(message)
        return None
    try:
        mesh = cached_mesh(f"marker-mesh:{Path(path).resolve()}", lambda: load_mesh(path), Path(path).stem)
    except Exception as exc:  # a mesh file we cannot read is reported, not fatal
        problems.append(f"MESH_RESOURCE {uri!r} could not be loaded: {exc}")
        return None
    return bpy.data.objects.new(name, mesh)


def _default_resolve(uri: str) -> Path | None:
    if uri.startswith("file://"):
        return Path(uri[len("file://"):])
    if "://" not in uri:
        return Path(uri)
    return None
