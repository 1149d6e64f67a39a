"""Marker tracks (:class:`~apollo_blender_core.planning.markers.MarkerTrack`) into Blender objects."""

from apollo_blender_core.blender.markers.shapes import (
    GN_KINDS,
    MODIFIER_NAME,
    ResourceResolver,
    build_marker_objects,
    geometries_mesh,
    marker_input,
    marker_object,
    object_scale,
)

__all__ = ["GN_KINDS", "MODIFIER_NAME", "ResourceResolver", "build_marker_objects", "geometries_mesh",
           "marker_input", "marker_object", "object_scale"]
