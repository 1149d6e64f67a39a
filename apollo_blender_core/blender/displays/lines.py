"""Line displays in Blender: one object per topic whose mesh holds every kept polyline (vertices and edges),
swept into tubes of the line width (:func:`~apollo_blender_core.blender.geometry_nodes.tube`) on the frames of its
message (see :mod:`.spans`). A live view shows a newer track on the same object and mesh (:func:`update_lines`)."""

from __future__ import annotations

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
from apollo_blender_core.blender.geometry_nodes import tube
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays.lines import polyline_edges
from apollo_blender_core.planning.displays.model import DisplayTrack
from apollo_blender_core.planning.trails import trail_frame

LINES_GROUP = "apollo_display_lines"


def _lines_tree() -> Any:
    def build(tree: Any, shown: Any, group_in: Any) -> Any:
        return keep_colour_names(tree, group_in, tube(tree, shown, group_in.outputs["Radius"]))

    return display_node_group(LINES_GROUP, build, radius_input=True)


def add_polylines(points: ArrayLike, counts: ArrayLike | None = None, *, closed: bool = False,
                  radius: float = 0.015, colors: ArrayLike | None = None, start_frames: ArrayLike | None = None,
                  end_frames: ArrayLike | None = None, name: str = "polylines", collection: Any | None = None) -> Any:
    """One object drawing polylines as tubes of ``radius`` metres: ``points`` (n, 3) world coordinates, polyline
    after polyline, ``counts`` the points of each (None: one polyline of all), ``closed`` to join each end to its
    start. ``colors`` and the frame spans are one value or one per point (see :func:`add_points`)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    sizes = np.array([p.shape[0]]) if counts is None else np.asarray(counts, dtype=np.int64).reshape(-1)
    if int(sizes.sum()) != p.shape[0] or np.any(sizes < 0):
        raise ReplayError(f"{name}: polyline counts {sizes.tolist()} do not add up to the {p.shape[0]} points")
    mesh = span_mesh(name, p, start_frames, end_frames, colors, polyline_edges(sizes, closed))
    return display_object(name, mesh, _lines_tree(), collection, radius)


def add_polyline(points: ArrayLike, *, closed: bool = False, radius: float = 0.015,
                 color: ArrayLike | None = None, name: str = "polyline", collection: Any | None = None) -> Any:
    """One polyline through ``points`` (n, 3) as a tube of ``radius`` metres, in one linear RGB(A) ``color``."""
    return add_polylines(points, None, closed=closed, radius=radius, colors=color, name=name, collection=collection)


def lines_mesh(track: DisplayTrack, name: str, *, into: Any = None) -> Any:
    """The mesh of a ``lines`` track: every kept polyline, its points tagged with its message's frames (``into``:
    an existing display mesh to rewrite instead)."""
    g = track.geometry
    return span_mesh(name, g.points, np.repeat(g.start_frame, g.counts), np.repeat(g.end_frame, g.counts),
                     np.repeat(g.colors, g.counts, axis=0), polyline_edges(g.counts, g.closed), into=into)


def apply_lines(track: DisplayTrack, collection: Any) -> list[Any]:
    """The object of a ``lines`` track (:class:`~apollo_blender_core.planning.displays.PolylineSet`)."""
    name = f"{track.collection_name}/lines"
    return [display_object(name, lines_mesh(track, name), _lines_tree(), collection, track.geometry.radius_m)]


TRAIL_PROPERTY = "apollo_trail"
"""Custom property of a trail's object: the frame whose path it draws."""


def apply_trail(track: DisplayTrack, collection: Any) -> list[Any]:
    """The object of a trail track (:mod:`apollo_blender_core.planning.trails`): its segments as tubes, each shown
    from the frame it was reached on, with :data:`TRAIL_PROPERTY` naming the frame it follows."""
    objects = apply_lines(track, collection)
    for obj in objects:
        obj[TRAIL_PROPERTY] = trail_frame(track)
    return objects


def update_lines(shown: DisplayTrack, track: DisplayTrack, objects: list[Any]) -> bool:
    """Show ``track`` on the ``objects`` that :func:`apply_lines` made for ``shown``, its mesh rewritten in place
    (any number of polylines and points)."""
    if len(objects) != 1:
        return False
    lines_mesh(track, objects[0].data.name, into=objects[0].data)
    set_display_look(objects[0], _lines_tree(), track.geometry.radius_m)
    return True
