"""Point displays in Blender: one object per topic whose mesh holds every kept point, shown as a point cloud of
the given radius on the frames of its message (see :mod:`.spans`)."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from apollo_blender_core.blender.displays.spans import display_node_group, display_object, span_mesh
from apollo_blender_core.planning.displays.model import DisplayTrack

POINTS_GROUP = "apollo_display_points"


def _points_tree() -> Any:
    def build(tree: Any, shown: Any, group_in: Any) -> Any:
        to_points = tree.nodes.new("GeometryNodeMeshToPoints")
        tree.links.new(shown, to_points.inputs["Mesh"])
        tree.links.new(group_in.outputs["Radius"], to_points.inputs["Radius"])
        return to_points.outputs["Points"]

    return display_node_group(POINTS_GROUP, build, radius_input=True)


def add_points(points: ArrayLike, colors: ArrayLike | None = None, radius: float = 0.005, *,
               start_frames: ArrayLike | None = None, end_frames: ArrayLike | None = None, name: str = "points",
               collection: Any | None = None) -> Any:
    """A point cloud object: ``points`` (n, 3) metres in world coordinates, ``colors`` one linear RGB(A) or (n, 3|4)
    (white when None), spheres of ``radius`` metres when rendered. With ``start_frames``/``end_frames`` (one value
    or (n,) each) a point shows only on ``start <= frame < end``. Returns the object (in the scene's collection
    unless ``collection`` is given)."""
    mesh = span_mesh(name, points, start_frames, end_frames, colors)
    return display_object(name, mesh, _points_tree(), collection, radius)


def apply_points(track: DisplayTrack, collection: Any) -> list[Any]:
    """The object of a ``points`` track (:class:`~apollo_blender_core.planning.displays.PointSet`)."""
    name = f"{track.collection_name}/points"
    return [display_object(name, points_mesh(track, name), _points_tree(), collection, track.geometry.radius_m)]


def points_mesh(track: DisplayTrack, name: str) -> Any:
    """The mesh of a ``points`` track: every kept point tagged with its message's frames (what
    :func:`apply_points` shows; a live view swaps it in for the newer message)."""
    g = track.geometry
    start, end = g.point_frames()
    return span_mesh(name, g.points, start, end, g.colors)
