"""World displays in Blender: :func:`apply_displays` turns planned
:class:`~apollo_blender_core.planning.displays.DisplayTrack` s into one collection ``displays/<topic>`` each, with
one object per topic (never one per message), dispatching on the track's kind through :data:`DISPLAY_APPLIERS`.

Script builders with the same machinery: :func:`add_points` (a point cloud), :func:`add_polyline` /
:func:`add_polylines` (tubes), :func:`add_arrows` (arrows at poses). Every object shows only the elements whose
frame span holds the scene's current frame (Geometry Nodes, see :mod:`.spans`).

A live view shows each newer track of a topic on the objects it shows with :data:`DISPLAY_UPDATERS`: their meshes
and images rewritten in place (creating or deleting a data-block makes Blender rebuild the scene's relations).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import bpy

from apollo_blender_core.blender.displays.arrows import add_arrows, apply_arrows, update_arrows
from apollo_blender_core.blender.displays.camera import (
    apply_camera,
    apply_camera_images,
    update_camera,
    update_camera_images,
    use_camera,
)
from apollo_blender_core.blender.displays.lines import (
    add_polyline,
    add_polylines,
    apply_lines,
    apply_trail,
    update_lines,
)
from apollo_blender_core.blender.displays.maps import apply_maps, update_textured_planes
from apollo_blender_core.blender.displays.points import add_points, apply_points, update_points
from apollo_blender_core.blender.displays.trajectories import apply_trajectories
from apollo_blender_core.planning.displays.arrows import ARROWS_KIND
from apollo_blender_core.planning.displays.camera import CAMERA_KIND, IMAGE_KIND
from apollo_blender_core.planning.displays.lines import LINES_KIND
from apollo_blender_core.planning.displays.maps import MAP_KIND
from apollo_blender_core.planning.displays.model import DisplayTrack
from apollo_blender_core.planning.displays.points import POINTS_KIND
from apollo_blender_core.planning.displays.trajectories import TRAJECTORY_KIND
from apollo_blender_core.planning.trails import TRAIL_KIND

ApplyDisplay = Callable[[DisplayTrack, Any], list[Any]]
"""An applier: a track and its (new, empty) collection -> the objects it created there."""

DISPLAY_APPLIERS: dict[str, ApplyDisplay] = {
    POINTS_KIND: apply_points,
    LINES_KIND: apply_lines,
    ARROWS_KIND: apply_arrows,
    MAP_KIND: apply_maps,
    CAMERA_KIND: apply_camera,
    IMAGE_KIND: apply_camera_images,
    TRAJECTORY_KIND: apply_trajectories,
    TRAIL_KIND: apply_trail,
}
"""Track kind -> applier. Kinds in other modules register by adding theirs here."""

UpdateDisplay = Callable[[DisplayTrack, DisplayTrack, list[Any]], bool]
"""An updater: (the track shown, a newer track of its topic, the objects its applier made) -> whether it showed the
newer track on those objects, in place (False: nothing changed, apply it anew)."""

DISPLAY_UPDATERS: dict[str, UpdateDisplay] = {
    POINTS_KIND: update_points,
    LINES_KIND: update_lines,
    ARROWS_KIND: update_arrows,
    MAP_KIND: update_textured_planes,
    CAMERA_KIND: update_camera,
    IMAGE_KIND: update_camera_images,
}
"""Track kind -> updater, for the kinds a live view rewrites in place."""

__all__ = ["DISPLAY_APPLIERS", "DISPLAY_UPDATERS", "add_arrows", "add_points", "add_polyline", "add_polylines",
           "apply_display", "apply_displays", "use_camera"]


def apply_displays(tracks: Sequence[DisplayTrack], parent_collection: Any | None = None,
                   problems: list[str] | None = None) -> dict[str, Any]:
    """Create each track's collection ``displays/<topic>`` under ``parent_collection`` (the scene's when None) and
    its objects; returns topic -> collection. A track of a kind without an applier is skipped and reported in
    ``problems``; the tracks' own problems are appended there too."""
    parent = parent_collection or bpy.context.scene.collection
    out: dict[str, Any] = {}
    for track in tracks:
        if problems is not None:
            problems.extend(p for p in track.problems if p not in problems)
        if track.kind not in DISPLAY_APPLIERS:
            if problems is not None:
                problems.append(f"display {track.topic}: no Blender display for kind {track.kind!r}; skipped")
            continue
        collection = bpy.data.collections.new(track.collection_name)
        parent.children.link(collection)
        apply_display(track, collection)
        out[track.topic] = collection
    return out


def apply_display(track: DisplayTrack, collection: Any) -> list[Any]:
    """The objects of one track, created in ``collection`` by its kind's applier (none for an unknown kind)."""
    apply = DISPLAY_APPLIERS.get(track.kind)
    return [] if apply is None else apply(track, collection)
