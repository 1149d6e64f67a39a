"""Point displays in Blender: a topic's kept points, shown as spheres of the given radius on the frames of their
message (see :mod:`.spans`): a point cloud (Cycles renders each point as a true sphere) or, with the modifier's
``Mesh Points`` input on, a mesh of small smooth icospheres, which Workbench shows in each point's colour (it draws
point clouds grey) and EEVEE shades as spheres (it draws a point cloud's points as flat diamonds).
:func:`~apollo_blender_core.blender.scene.apply_look` sets that input for the engine.

A large topic is split by time into a few blocks of consecutive messages, one object each, keyed visible only on
the frames its messages can show (from its first start frame to its last end frame): a frame evaluates only the
blocks that can show something there, and the union of the visible blocks is the same point set as one object
holding every point. A live view shows a newer track on the same object and mesh (:func:`update_points`)."""

from __future__ import annotations

import math
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.blender.animation import keyframe_visibility
from apollo_blender_core.blender.displays.spans import (
    ALWAYS,
    display_node_group,
    display_object,
    keep_colour_names,
    set_display_look,
    span_mesh,
)
from apollo_blender_core.blender.geometry_nodes import instances_realized, shade_smooth
from apollo_blender_core.planning.displays.model import DisplayTrack

POINTS_GROUP = "apollo_display_points"
MESH_POINTS_INPUT = "Mesh Points"
"""Boolean input of the points modifier: spheres as mesh geometry (on) or a point cloud (off, the default)."""
SPHERE_SUBDIVISIONS = 1
"""Icosphere subdivisions of a mesh point: an icosahedron (12 vertices, 20 faces), round at the few pixels a point
covers and light enough for clouds of 100k points."""
POINTS_PER_BLOCK = 400_000
"""Points an object of a topic holds at most (whole messages; more when :data:`MAX_BLOCKS` would be passed)."""
MAX_BLOCKS = 32
"""Objects a topic is split into at most."""


def _points_tree() -> Any:
    def build(tree: Any, shown: Any, group_in: Any) -> Any:
        nodes, links = tree.nodes, tree.links
        to_points = nodes.new("GeometryNodeMeshToPoints")
        links.new(shown, to_points.inputs["Mesh"])
        links.new(group_in.outputs["Radius"], to_points.inputs["Radius"])
        sphere = nodes.new("GeometryNodeMeshIcoSphere")
        sphere.inputs["Radius"].default_value = 1.0
        sphere.inputs["Subdivisions"].default_value = SPHERE_SUBDIVISIONS
        spheres = instances_realized(tree, shown, shade_smooth(tree, sphere.outputs["Mesh"]),
                                     scale=group_in.outputs["Radius"])
        switch = nodes.new("GeometryNodeSwitch")
        switch.input_type = "GEOMETRY"
        links.new(group_in.outputs[MESH_POINTS_INPUT], switch.inputs["Switch"])
        links.new(to_points.outputs["Points"], switch.inputs["False"])
        links.new(keep_colour_names(tree, group_in, spheres), switch.inputs["True"])
        return switch.outputs[0]

    return display_node_group(POINTS_GROUP, build, radius_input=True, switches=(MESH_POINTS_INPUT,))


def add_points(points: ArrayLike, colors: ArrayLike | None = None, radius: float = 0.005, *,
               start_frames: ArrayLike | None = None, end_frames: ArrayLike | None = None, name: str = "points",
               collection: Any | None = None) -> Any:
    """A point cloud object: ``points`` (n, 3) metres in world coordinates, ``colors`` one linear RGB(A) or (n, 3|4)
    (white when None), spheres of ``radius`` metres when rendered. With ``start_frames``/``end_frames`` (one value
    or (n,) each) a point shows only on ``start <= frame < end``. Returns the object (in the scene's collection
    unless ``collection`` is given)."""
    mesh = span_mesh(name, points, start_frames, end_frames, colors)
    return _without_shadows(display_object(name, mesh, _points_tree(), collection, radius))


def _without_shadows(obj: Any) -> Any:
    """``obj``, casting no Workbench shadow: the shadow volumes of 100k mesh spheres made a 640x360 frame take
    300 s, not 30 s, and a cloud's shadow on the ground is noise in a figure."""
    obj.display.show_shadows = False
    return obj


def message_blocks(counts: ArrayLike, points_per_block: int = POINTS_PER_BLOCK) -> NDArray[np.int64]:
    """Message boundaries ``[0, ..., M]`` cutting messages of ``counts`` points into at most :data:`MAX_BLOCKS`
    blocks of about equal points (``points_per_block`` at most, unless a message alone holds more)."""
    sizes = np.asarray(counts, dtype=np.int64)
    total = int(sizes.sum())
    blocks = min(MAX_BLOCKS, max(1, math.ceil(total / max(1, points_per_block))))
    ends = np.cumsum(sizes)
    cuts = np.searchsorted(ends, (np.arange(1, blocks, dtype=np.int64) * total) // blocks, side="right")
    return np.unique(np.concatenate([[0], cuts, [sizes.size]])).astype(np.int64)


def apply_points(track: DisplayTrack, collection: Any, points_per_block: int = POINTS_PER_BLOCK) -> list[Any]:
    """The objects of a ``points`` track (:class:`~apollo_blender_core.planning.displays.PointSet`): one when it
    holds at most ``points_per_block`` points, else one per block of messages (:func:`message_blocks`), named
    ``<collection>/points/<k>`` and keyed visible on its block's frames only."""
    name = f"{track.collection_name}/points"
    bounds = message_blocks(track.geometry.counts, points_per_block)
    if bounds.size <= 2:
        return [_points_object(track, name, collection)]
    return [_points_object(track, f"{name}/{k}", collection, slice(first, stop))
            for k, (first, stop) in enumerate(zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True))]


def _points_object(track: DisplayTrack, name: str, collection: Any, messages: slice | None = None) -> Any:
    obj = _without_shadows(display_object(name, points_mesh(track, name, messages), _points_tree(), collection,
                                          track.geometry.radius_m))
    if messages is not None:
        _key_block_span(obj, track.geometry.start_frame[messages], track.geometry.end_frame[messages])
    return obj


def _key_block_span(obj: Any, start_frames: NDArray[Any], end_frames: NDArray[Any]) -> None:
    """Key ``obj`` visible on ``min(start) <= frame < max(end)`` only (hidden throughout when that is empty)."""
    first, stop = int(start_frames.min()), int(end_frames.max())
    if first >= stop:
        frames, visible = [0], [False]
    else:
        frames, visible = [first - 1, first], [False, True]
        if first == ALWAYS[0]:
            frames, visible = [first], [True]
        if stop != ALWAYS[1]:
            frames, visible = [*frames, stop], [*visible, False]
    keyframe_visibility(obj, frames, visible)
    now = bpy.context.scene.frame_current
    obj.hide_viewport = obj.hide_render = not first <= now < stop


def points_mesh(track: DisplayTrack, name: str, messages: slice | None = None, *, into: Any = None) -> Any:
    """The mesh of a ``points`` track: every kept point (of the ``messages`` range, all when None) tagged with its
    message's frames (what :func:`apply_points` shows; a live view rewrites its shown mesh, ``into``, with the
    newer message)."""
    g = track.geometry
    selected = slice(0, g.counts.size) if messages is None else messages
    offsets = np.concatenate([[0], np.cumsum(g.counts)])
    points = slice(int(offsets[selected.start]), int(offsets[selected.stop]))
    counts = g.counts[selected]
    start, end = np.repeat(g.start_frame[selected], counts), np.repeat(g.end_frame[selected], counts)
    return span_mesh(name, g.points[points], start, end, g.colors[points], into=into)


def update_points(shown: DisplayTrack, track: DisplayTrack, objects: list[Any]) -> bool:
    """Show ``track`` on the ``objects`` that :func:`apply_points` made for ``shown``, its mesh rewritten in place,
    when both are one object (not split into blocks)."""
    if len(objects) != 1 or message_blocks(track.geometry.counts).size > 2:
        return False
    points_mesh(track, objects[0].data.name, into=objects[0].data)
    set_display_look(objects[0], _points_tree(), track.geometry.radius_m)
    return True
