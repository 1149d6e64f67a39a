"""Arrow displays in Blender: one object per topic whose mesh holds one vertex per arrow (its base, with its
rotation as the quaternion point attribute ``apollo_rotation``); Geometry Nodes put a shaft and head pointing along
the arrow's x axis on the vertices shown on the current frame and realise them (see :mod:`.spans`). A live view
shows a newer track on the same object and mesh (:func:`update_arrows`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender.displays.spans import (
    display_node_group,
    display_object,
    keep_colour_names,
    set_display_look,
    span_mesh,
)
from apollo_blender_core.blender.geometry_nodes import instances_realized, named_attribute
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz
from apollo_blender_core.planning.displays.model import DisplayTrack

ROTATION_ATTRIBUTE = "apollo_rotation"
ARROW_SECTIONS = 16
"""Vertices around the shaft and the head; the head's tip is one vertex."""


def _arrow_tree(shaft_length: float, shaft_radius: float, head_length: float, head_radius: float) -> Any:
    """The node group of one arrow shape (one per distinct shape and file)."""
    shape = (shaft_length, shaft_radius, head_length, head_radius)

    def build(tree: Any, shown: Any, group_in: Any) -> Any:
        nodes, links = tree.nodes, tree.links
        join = nodes.new("GeometryNodeJoinGeometry")
        for radius_bottom, radius_top, depth, bottom in ((shaft_radius, shaft_radius, shaft_length, 0.0),
                                                         (head_radius, 0.0, head_length, shaft_length)):
            part = nodes.new("GeometryNodeMeshCone")  # along z, from z = 0 to z = depth
            part.inputs["Vertices"].default_value = ARROW_SECTIONS
            part.inputs["Radius Bottom"].default_value = radius_bottom
            part.inputs["Radius Top"].default_value = radius_top
            part.inputs["Depth"].default_value = depth
            move = nodes.new("GeometryNodeTransform")
            move.inputs["Translation"].default_value = (0.0, 0.0, bottom)
            links.new(part.outputs["Mesh"], move.inputs["Geometry"])
            links.new(move.outputs["Geometry"], join.inputs["Geometry"])
        along_x = nodes.new("GeometryNodeTransform")  # +90 degrees about y turns +z into +x
        along_x.inputs["Rotation"].default_value = (0.0, math.pi / 2, 0.0)
        links.new(join.outputs["Geometry"], along_x.inputs["Geometry"])
        rotation = named_attribute(tree, ROTATION_ATTRIBUTE, "QUATERNION")
        arrows = instances_realized(tree, shown, along_x.outputs["Geometry"], rotation=rotation)
        return keep_colour_names(tree, group_in, arrows)

    return display_node_group("apollo_display_arrow_" + "_".join(f"{v:.6g}" for v in shape), build)


def add_arrows(T_world_arrow: ArrayLike, *, shaft_length: float = 1.0, shaft_radius: float = 0.05,
               head_length: float = 0.3, head_radius: float = 0.1, colors: ArrayLike | None = None,
               start_frames: ArrayLike | None = None, end_frames: ArrayLike | None = None, name: str = "arrows",
               collection: Any | None = None) -> Any:
    """One object drawing an arrow at each pose of ``T_world_arrow`` (n, 4, 4): a shaft from the pose's position
    along its x axis, then a head whose tip lies ``shaft_length + head_length`` metres from the position (RViz's
    Pose display proportions by default). ``colors`` and the frame spans: one value or one per arrow."""
    T = np.asarray(T_world_arrow, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ReplayError(f"{name}: arrow poses must have shape (n, 4, 4), got {T.shape}")
    mesh = span_mesh(name, T[:, :3, 3], start_frames, end_frames, colors)
    _write_rotations(mesh, T)
    return display_object(name, mesh, _arrow_tree(shaft_length, shaft_radius, head_length, head_radius), collection)


def _write_rotations(mesh: Any, T_world_arrow: np.ndarray) -> None:
    rotations = matrix_to_quaternion_wxyz(T_world_arrow[:, :3, :3]).reshape(-1, 4)
    layer = mesh.attributes.get(ROTATION_ATTRIBUTE) or mesh.attributes.new(ROTATION_ATTRIBUTE, "QUATERNION", "POINT")
    layer.data.foreach_set("value", np.ascontiguousarray(rotations, dtype=np.float32).reshape(-1))


def _track_tree(track: DisplayTrack) -> Any:
    g = track.geometry
    return _arrow_tree(g.shaft_length_m, g.shaft_radius_m, g.head_length_m, g.head_radius_m)


def arrows_mesh(track: DisplayTrack, name: str, *, into: Any = None) -> Any:
    """The mesh of an ``arrows`` track: one vertex per arrow (its base, its rotation as ``apollo_rotation``)
    tagged with its message's frames (``into``: an existing display mesh to rewrite instead)."""
    g = track.geometry
    mesh = span_mesh(name, g.T_world_arrow[:, :3, 3], np.repeat(g.start_frame, g.counts),
                     np.repeat(g.end_frame, g.counts), np.repeat(g.colors, g.counts, axis=0), into=into)
    _write_rotations(mesh, np.asarray(g.T_world_arrow, dtype=np.float64).reshape(-1, 4, 4))
    return mesh


def apply_arrows(track: DisplayTrack, collection: Any) -> list[Any]:
    """The object of an ``arrows`` track (:class:`~apollo_blender_core.planning.displays.ArrowSet`)."""
    name = f"{track.collection_name}/arrows"
    return [display_object(name, arrows_mesh(track, name), _track_tree(track), collection)]


def update_arrows(shown: DisplayTrack, track: DisplayTrack, objects: list[Any]) -> bool:
    """Show ``track`` on the ``objects`` that :func:`apply_arrows` made for ``shown``, its mesh rewritten in place
    (any number of arrows; a new arrow shape changes the modifier's node group)."""
    if len(objects) != 1:
        return False
    arrows_mesh(track, objects[0].data.name, into=objects[0].data)
    set_display_look(objects[0], _track_tree(track))
    return True
