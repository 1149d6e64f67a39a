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

Modules: :mod:`.shapes` (the objects, meshes and node groups of each kind: :func:`marker_object` for one
geometry) and :mod:`.tracks` (:func:`build_marker_objects`: whole tracks, keyed where they change). The Geometry
Nodes pieces come from :mod:`apollo_blender_core.blender.geometry_nodes`.
"""

from apollo_blender_core.blender.markers.shapes import (
    GN_KINDS,
    MODIFIER_NAME,
    NODE_GROUP_PREFIX,
    VERSION_ATTRIBUTE,
    ResourceResolver,
    geometries_mesh,
    gn_marker_object,
    marker_input,
    marker_node_group,
    marker_object,
    mesh_resource_object,
    object_scale,
    text_object,
)
from apollo_blender_core.blender.markers.tracks import build_marker_objects, track_mesh

__all__ = [
    "GN_KINDS",
    "MODIFIER_NAME",
    "NODE_GROUP_PREFIX",
    "VERSION_ATTRIBUTE",
    "ResourceResolver",
    "build_marker_objects",
    "geometries_mesh",
    "gn_marker_object",
    "marker_input",
    "marker_node_group",
    "marker_object",
    "mesh_resource_object",
    "object_scale",
    "text_object",
    "track_mesh",
]
