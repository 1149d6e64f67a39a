"""Marker tracks (:class:`~apollo_blender_core.planning.markers.MarkerTrack`) into Blender objects: O(identities).

Each marker identity becomes one collection ``markers/<ns>/<id>``. Inside it:

- ``cubes``/``spheres``/``cylinders``/``lines``/``triangles`` kinds: **one object per track**. Its mesh holds every
  distinct geometry of the track once (points, edges or faces), each vertex tagged with the integer point attribute
  ``apollo_version``. A Geometry Nodes modifier keeps only the vertices of the geometry whose index is keyed on the
  modifier's ``Version`` input (CONSTANT keys, written only where it changes), then instances unit cubes/spheres/
  cylinders on the points (scaled by the keyed ``Scale`` input) or sweeps the edges into tubes of the keyed width.
  So 100 line strips whose points change at 30 Hz for ten minutes are 100 objects whose meshes hold the points of
  the versions actually shown, and Blender builds tubes only for the current frame.
- ``text`` and ``mesh`` kinds: one object per distinct text / mesh resource, keyed visible where it is current.

Every object's pose (location + quaternion), object colour and visibility are keyed with CONSTANT interpolation
only at the frames where they change, so a static marker costs a handful of keys however long it lives.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.blender import geometry_nodes as gn
from apollo_blender_core.blender.animation import keyframe_block, keyframe_channel
from apollo_blender_core.blender.compat import set_corner_vertices, set_edge_vertices, set_vertex_positions
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MESH_COLORS_PROPERTY, shared_material
from apollo_blender_core.model.transforms import continuous_quaternions, matrix_to_quaternion_wxyz
from apollo_blender_core.planning.markers import MarkerGeometries, MarkerGeometry, MarkerTimeline, MarkerTrack

VERSION_ATTRIBUTE = "apollo_version"
MODIFIER_NAME = "apollo_marker"
NODE_GROUP_PREFIX = "apollo_marker_"
GN_KINDS = ("cubes", "spheres", "cylinders", "lines", "triangles")
FACE_CAMERA_CONSTRAINT = "apollo_face_camera"  # the name blender/scene.py retargets when it places a camera

# resolve a mesh_resource URI to a local file (None: cannot)
ResourceResolver = Callable[[str], "Path | None"]


def build_marker_objects(
    timeline: MarkerTimeline,
    frame_numbers: Any,
    parent_collection: Any,
    *,
    resolve_resource: ResourceResolver | None = None,
    problems: list[str] | None = None,
) -> dict[str, Any]:
    """Create one collection per marker identity under ``parent_collection``; returns name -> collection.

    Args:
        timeline: the planned markers.
        frame_numbers: (F,) Blender frame numbers of the timeline's frames.
        parent_collection: where the ``markers/...`` collections go.
        resolve_resource: turns MESH_RESOURCE URIs into files; unresolved ones are reported once and skipped.
        problems: list to append what could not be built to.
    """
    frames = np.asarray(frame_numbers, dtype=np.float64).reshape(-1)
    problems = problems if problems is not None else []
    out: dict[str, Any] = {}
    for name, tracks in timeline.identities().items():
        collection = bpy.data.collections.new(name)
        parent_collection.children.link(collection)
        out[name] = collection
        for track in tracks:
            if track.kind in GN_KINDS:
                _build_gn_track(track, frames, collection)
            elif track.kind == "text":
                _build_per_geometry(track, frames, collection, _text_object)
            elif track.kind == "mesh":
                _build_per_geometry(track, frames, collection,
                                    lambda t, g, i: _mesh_resource_object(t, g, i, resolve_resource, problems))
    return out


# ----------------------------------------------------------------------------------------------------------------
# keys only where values change: worked out on the track's distinct looks (pose, scale, colour rows), not per frame

# what a track holds on frames where it is not alive (as MarkerTrack gives them): seen only by never-alive objects
_DEAD_POSE = np.eye(4)
_DEAD_SCALE = np.zeros(3)
_DEAD_COLOR = np.zeros(4, np.float32)


def _forward_fill(values: NDArray[Any], alive: NDArray[Any]) -> NDArray[Any]:
    """Values at dead frames replaced by the last alive value (the first alive one before any)."""
    if alive.all() or not alive.any():
        return values
    idx = np.where(alive, np.arange(alive.size), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.flatnonzero(alive)[0])
    filled: NDArray[Any] = values[idx]
    return filled


def _look_changes(track: MarkerTrack, alive: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any]]:
    """``(at, rows)``: the frame indices (K,) where the look shown changes, considering alive frames only (dead
    frames hold the last alive look), and the look row (K,) from each (-1: the not-alive values)."""
    filled = _forward_fill(track.look_index, alive)
    at = np.flatnonzero(np.concatenate([[True], filled[1:] != filled[:-1]]))
    return at, filled[at]


def _look_values(table: NDArray[Any], dead: NDArray[Any], rows: NDArray[Any]) -> NDArray[Any]:
    """``table[rows]``, with the ``dead`` values for rows -1."""
    values: NDArray[Any] = np.concatenate([table, dead[None]])[rows]
    return values


def _key_rows(id_block: Any, data_path: str, frames: NDArray[Any], values: NDArray[Any]) -> None:
    """CONSTANT keys of ``values (K, c)`` at ``frames (K,)``, only where a row differs from the one before."""
    values = values.reshape(values.shape[0], -1)
    changed = np.ones(values.shape[0], bool)
    changed[1:] = np.any(values[1:] != values[:-1], axis=1)
    keyframe_block([(id_block, data_path, c, None) for c in range(values.shape[1])], frames[changed],
                   values[changed], interpolation="CONSTANT")


def _key_pose(obj: Any, frames: NDArray[Any], track: MarkerTrack, rows: NDArray[Any], scale: bool) -> None:
    """Location + quaternion (and, with ``scale``, the object scale) of the looks ``rows`` at ``frames``."""
    obj.rotation_mode = "QUATERNION"
    T = _look_values(track.look_pose, _DEAD_POSE, rows)
    q = continuous_quaternions(matrix_to_quaternion_wxyz(T[:, :3, :3]))
    _key_rows(obj, "location", frames, T[:, :3, 3])
    _key_rows(obj, "rotation_quaternion", frames, q)
    if scale:
        _key_rows(obj, "scale", frames, object_scale(track.kind, _look_values(track.look_scale, _DEAD_SCALE, rows)))


def _key_visibility(obj: Any, frames: NDArray[Any], alive: NDArray[Any]) -> None:
    hidden = (~alive).astype(np.float64)
    at = np.flatnonzero(np.concatenate([[True], hidden[1:] != hidden[:-1]]))
    keyframe_block([(obj, "hide_render", 0, None), (obj, "hide_viewport", 0, None)], frames[at],
                   np.repeat(hidden[at, None], 2, axis=1), interpolation="CONSTANT")
    obj.hide_render = bool(hidden[0])
    obj.hide_viewport = bool(hidden[0])


def _key_color(obj: Any, frames: NDArray[Any], track: MarkerTrack, rows: NDArray[Any]) -> None:
    _key_rows(obj, "color", frames, _look_values(track.look_color, _DEAD_COLOR, rows).astype(np.float64))


# ----------------------------------------------------------------------------------------------------------------
# Geometry Nodes kinds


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


def track_mesh(track: MarkerTrack, name: str) -> Any:
    """All geometries of a track in one mesh, each vertex tagged with its geometry index (``apollo_version``)."""
    return geometries_mesh(track.kind, track.geometries, name)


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


def _build_gn_track(track: MarkerTrack, frames: NDArray[Any], collection: Any) -> Any:
    name = f"{track.collection_name}/{track.kind}"
    obj = gn_marker_object(track.kind, track_mesh(track, name), name)
    collection.objects.link(obj)
    alive = track.alive
    version_path = f'modifiers["{MODIFIER_NAME}"]["{marker_input(obj, "Version")}"]'
    scale_path = f'modifiers["{MODIFIER_NAME}"]["{marker_input(obj, "Scale")}"]'
    version = np.where(alive, track.geometry_index, -1).astype(np.float64)
    at = np.flatnonzero(np.concatenate([[True], version[1:] != version[:-1]]))
    keyframe_channel(obj, version_path, 0, frames[at], version[at], interpolation="CONSTANT")
    at, rows = _look_changes(track, alive)
    if track.kind != "triangles":
        _key_rows(obj, scale_path, frames[at], _look_values(track.look_scale, _DEAD_SCALE, rows))
    _key_color(obj, frames[at], track, rows)
    _key_pose(obj, frames[at], track, rows, False)
    _key_visibility(obj, frames, alive)
    obj["apollo_marker"] = f"{track.topic} {track.ns}/{track.marker_id} {track.kind}"
    return obj


# ----------------------------------------------------------------------------------------------------------------
# one object per distinct geometry: text and mesh resources


def _build_per_geometry(track: MarkerTrack, frames: NDArray[Any], collection: Any,
                        make: Callable[[MarkerTrack, Any, int], Any]) -> None:
    for index, geometry in enumerate(track.geometries):
        obj = make(track, geometry, index)
        if obj is None:
            continue
        collection.objects.link(obj)
        alive = track.geometry_index == index
        obj[MESH_COLORS_PROPERTY] = 0.0
        at, rows = _look_changes(track, alive)
        _key_color(obj, frames[at], track, rows)
        _key_pose(obj, frames[at], track, rows, True)
        _key_visibility(obj, frames, alive)
        obj["apollo_marker"] = f"{track.topic} {track.ns}/{track.marker_id} {track.kind}"


def _text_object(track: MarkerTrack, geometry: Any, index: int) -> Any:
    return text_object(f"{track.collection_name}/text.{index}", geometry.text)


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


def _mesh_resource_object(track: MarkerTrack, geometry: Any, index: int, resolve: ResourceResolver | None,
                          problems: list[str]) -> Any:
    return mesh_resource_object(f"{track.collection_name}/mesh.{index}", geometry.mesh_resource, resolve, problems,
                                track.collection_name)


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
