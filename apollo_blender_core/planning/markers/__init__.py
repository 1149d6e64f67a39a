"""Marker timelines with RViz semantics, planned onto replay frames (pure: numpy only).

A marker is identified by ``(topic, ns, id)``. ADD/MODIFY replaces the whole marker and restarts its lifetime,
DELETE removes one, DELETEALL removes every marker of the topic (or only of ``ns`` when set). Lifetimes count from
the message's log time. ``frame_locked`` markers follow their frame at every frame; the others are placed once with
the transform at their stamp (stamp 0: the log time, RViz's "latest").

Every marker version is expanded into one of a few primitive *kinds* expressed in the marker's own pose frame:

================  ==================================================================================
kind              geometry of one version
================  ==================================================================================
``cubes``         ``points`` are cube centres; per-frame ``scale`` = edge lengths (CUBE, CUBE_LIST, POINTS)
``spheres``       ``points`` are centres; ``scale`` = diameters (SPHERE, SPHERE_LIST)
``cylinders``     ``points`` are centres; ``scale`` = x/y diameters, z height (CYLINDER)
``lines``         ``points`` + ``edges`` (m, 2); ``scale[0]`` = line width (LINE_STRIP, LINE_LIST)
``triangles``     ``points`` (scaled) + ``faces`` (k, 3) (TRIANGLE_LIST, ARROW as a generated mesh)
``text``          ``text``; ``scale[2]`` = text height (TEXT_VIEW_FACING)
``mesh``          ``mesh_resource``; ``scale`` per axis (MESH_RESOURCE)
================  ==================================================================================

Planning is columnar: the session decoder hands over each MarkerArray as one ``MarkerBlock`` of columns, and
:class:`MarkerTimelineBuilder` turns it into a few numbers per marker with numpy, never a Python object per marker.
A geometry or look (pose, scale, colour) equal to the marker's previous one is not stored again: a marker republished
unchanged at 30 Hz costs one geometry, and a version never alive at a frame costs no Blender data. Each track's
geometries come out as one :class:`MarkerGeometries` table (float32 points, as Blender stores them), which the
Blender layer turns into a handful of objects whose transform, scale, colour and "which geometry" are keyed only
where they change.

Modules: :mod:`.model` (constants, the timeline's types, colour and pose helpers), :mod:`.actions` (RViz's actions
and lifetimes, which the live view applies too), :mod:`.shapes` (one marker into its geometry), :mod:`.planner`
(:class:`MarkerTimelineBuilder`, :func:`build_marker_timeline`: reading markers into columns), :mod:`.row_store`
(the builder's log columns and its slabs of distinct geometries and looks) and :mod:`.frame_stage` (at ``finish``:
alive spans, poses from TF and geometry tables per track).
"""

from apollo_blender_core.planning.markers.model import (
    ADD,
    ARROW,
    CUBE,
    CUBE_LIST,
    CYLINDER,
    DEFAULT_MAX_POINTS,
    DELETE,
    DELETEALL,
    KIND_OF_TYPE,
    LINE_LIST,
    LINE_STRIP,
    MESH_RESOURCE,
    MODIFY_DEPRECATED,
    POINTS,
    SPHERE,
    SPHERE_LIST,
    TEXT_VIEW_FACING,
    TRIANGLE_LIST,
    TYPE_NAMES,
    Kind,
    MarkerEventLike,
    MarkerGeometries,
    MarkerGeometry,
    MarkerTimeline,
    MarkerTrack,
    TransformLookup,
    runs_of_true,
)
from apollo_blender_core.planning.markers.planner import MarkerTimelineBuilder, build_marker_timeline
from apollo_blender_core.planning.markers.shapes import ARROW_HEAD_FRACTION, ARROW_SEGMENTS, arrow_mesh
from apollo_blender_core.session.decode.marker_events import MarkerLike

__all__ = [
    "ADD", "ARROW", "ARROW_HEAD_FRACTION", "ARROW_SEGMENTS", "CUBE", "CUBE_LIST", "CYLINDER", "DEFAULT_MAX_POINTS",
    "DELETE", "DELETEALL", "KIND_OF_TYPE", "LINE_LIST", "LINE_STRIP", "MESH_RESOURCE", "MODIFY_DEPRECATED", "POINTS",
    "SPHERE", "SPHERE_LIST", "TEXT_VIEW_FACING", "TRIANGLE_LIST", "TYPE_NAMES", "Kind", "MarkerEventLike",
    "MarkerGeometries", "MarkerGeometry", "MarkerLike", "MarkerTimeline", "MarkerTimelineBuilder", "MarkerTrack",
    "TransformLookup", "arrow_mesh", "build_marker_timeline", "runs_of_true",
]
