"""Marker tracks (:class:`~apollo_blender_core.planning.markers.MarkerTrack`) into Blender objects, one
collection per identity, each object keyed only at the frames where its pose, scale, colour, geometry or
visibility changes (CONSTANT keys)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.blender.animation import keyframe_block, keyframe_channel
from apollo_blender_core.blender.markers.shapes import (
    GN_KINDS,
    MODIFIER_NAME,
    ResourceResolver,
    geometries_mesh,
    gn_marker_object,
    marker_input,
    mesh_resource_object,
    object_scale,
    text_object,
)
from apollo_blender_core.blender.materials import MESH_COLORS_PROPERTY
from apollo_blender_core.model.transforms import continuous_quaternions, matrix_to_quaternion_wxyz
from apollo_blender_core.planning.markers import MarkerTimeline, MarkerTrack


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
# Geometry Nodes kinds: one object per track


def track_mesh(track: MarkerTrack, name: str) -> Any:
    """All geometries of a track in one mesh, each vertex tagged with its geometry index (``apollo_version``)."""
    return geometries_mesh(track.kind, track.geometries, name)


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


def _mesh_resource_object(track: MarkerTrack, geometry: Any, index: int, resolve: ResourceResolver | None,
                          problems: list[str]) -> Any:
    return mesh_resource_object(f"{track.collection_name}/mesh.{index}", geometry.mesh_resource, resolve, problems,
                                track.collection_name)
