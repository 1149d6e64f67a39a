"""Apply a live frame to the scene: :class:`LiveView` poses a robot and shows markers and world displays from ready
arrays, with replay's own builders, so a live scene looks like the replay of its recording.

The frame is planned by the pure :mod:`apollo_blender_core.live` (fed by the ROS side's subscriptions); this
module reads only its arrays (:class:`~apollo_blender_core.live.mirror.LiveFrame`) and never touches ROS or a
session. The robot is spawned with
:class:`~apollo_blender_core.blender.robot_objects.ChainBlender` and posed through the same joint channels a replay keys
(``set_state``), its base pose on the root empty; a new ``robot_version`` respawns it.

Each marker identity is one object in the collection ``<collection>/markers``, built once by
:func:`~apollo_blender_core.blender.markers.marker_object` (replay's mesh, Geometry Nodes modifier, text or
mesh-resource object for its kind); its mesh is rewritten only when its geometry changes (in place when the
topology stays), its matrix, scale and colour set when they change, and a deleted or expired marker is hidden, its
object kept for the identity's next version. Each display topic shows in a collection ``displays/<topic>`` with
replay's applier (:func:`~apollo_blender_core.blender.displays.apply_display`); a newer track of the topic is
shown on the same objects, meshes and images, rewritten in place by its kind's updater
(:data:`~apollo_blender_core.blender.displays.DISPLAY_UPDATERS`: points, lines, arrows, maps, cameras), and applied
anew only when that cannot be done. Nothing is keyed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from mathutils import Matrix

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.displays import DISPLAY_UPDATERS, apply_display
from apollo_blender_core.blender.markers import (
    GN_KINDS,
    MODIFIER_NAME,
    geometries_mesh,
    marker_input,
    marker_object,
    object_scale,
)
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MESH_COLORS_PROPERTY
from apollo_blender_core.live.marker_mirror import LiveMarker, MarkerKey
from apollo_blender_core.live.mirror import LiveFrame
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz
from apollo_blender_core.planning.markers.model import MarkerGeometries
from apollo_blender_core.planning.picture import PictureCamera
from apollo_blender_core.planning.scene_geometry import CameraPlacement

LIVE_COLLECTION = "live"
MARKER_PROPERTY = "apollo_live_marker"


@dataclass
class _ShownMarker:
    obj: Any
    kind: str
    type: int
    geometry_key: bytes
    look: bytes = b""  # matrix, scale and colour last set


class LiveView:
    """The live objects of one scene, in the collection ``name`` (created, or emptied if it exists).

    Args:
        resolve_resource: MESH_RESOURCE URI -> local file (default: ``file://`` URIs and plain paths).
    """

    def __init__(self, name: str = LIVE_COLLECTION, *, scene: Any = None,
                 resolve_resource: Callable[[str], Path | None] | None = None) -> None:
        self.scene = scene or bpy.context.scene
        old = bpy.data.collections.get(name)
        if old is not None:
            _remove_collection(old)
        self.collection = bpy.data.collections.new(name)
        self.scene.collection.children.link(self.collection)
        self.marker_collection = bpy.data.collections.new(f"{self.collection.name}/markers")
        self.collection.children.link(self.marker_collection)
        self.robot: Any = None  # ChainBlender
        self.robot_version = 0
        self._pose: tuple[Any, Any] | None = None  # (q, T_fixed_root) the robot was last posed with
        self.resolve_resource = resolve_resource
        self.problems: list[str] = []
        self._markers: dict[MarkerKey, _ShownMarker] = {}
        self._displays: dict[str, tuple[Any, Any, list[Any]]] = {}  # topic -> (collection, track shown, objects)

    def apply(self, frame: LiveFrame, *, evaluate: bool = True) -> int:
        """Show ``frame``; returns the wall time (ns) when every matrix was set (and, with ``evaluate``, the
        scene's world matrices updated, as a redraw would)."""
        if frame.robot_version != self.robot_version:
            self._respawn(frame.robot)
            self.robot_version = frame.robot_version
        if self.robot is not None and frame.q is not None:
            q = np.asarray(frame.q, dtype=np.float64)
            base = np.asarray(frame.T_fixed_root, dtype=np.float64)
            if self._pose is None or not np.array_equal(q, self._pose[0]):
                self.robot.set_state(q)
            if self._pose is None or not np.array_equal(base, self._pose[1]):
                self.robot.set_base_pose(base)
            self._pose = (q.copy(), base.copy())
        for key in frame.removed_markers:
            self._hide_marker(key)
        for key in frame.changed_markers:
            self._show_marker(frame.markers[key])
        for topic in frame.removed_displays:
            self._clear_display(topic)
        for topic in frame.changed_displays:
            self._show_display(frame.displays[topic])
        if evaluate:
            bpy.context.view_layer.update()
        return time.time_ns()

    def _respawn(self, source: Any) -> None:
        from apollo_blender_core.blender.robot_objects import ChainBlender

        if self.robot is not None:
            self.robot.remove()
            self.robot = None
        self._pose = None
        if source is not None:
            spawn_from = source.chain if source.chain is not None else source.robot
            self.robot = ChainBlender.spawn(spawn_from, collection=self.collection)

    def picture_camera(self) -> PictureCamera | None:
        """The scene camera as the pure camera model display sizes in pixels are measured with (None: the scene has
        no perspective camera); pass it to the engine's ``step``."""
        return scene_picture_camera(self.scene)

    # -- markers ----------------------------------------------------------------------------------------------
    def marker_object(self, key: MarkerKey) -> Any:
        """The object showing marker ``key`` (None when it was never shown)."""
        shown = self._markers.get(key)
        return None if shown is None else shown.obj

    def _show_marker(self, marker: LiveMarker) -> None:
        shown = self._markers.get(marker.key)
        if shown is not None and (shown.kind != marker.kind or (
                marker.kind == "mesh" and shown.geometry_key != marker.geometry_key)):
            self._remove_marker(marker.key)  # another kind or mesh file: replay's object of it
            shown = None
        if shown is None:
            name = f"marker:{marker.key[0]}:{marker.key[1]}:{marker.key[2]}"
            obj = marker_object(marker.kind, marker.geometry, name, resolve_resource=self.resolve_resource,
                                problems=self.problems)
            if obj is None:
                return
            obj[MARKER_PROPERTY] = f"{marker.key[0]} {marker.key[1]} {marker.key[2]}"
            if marker.kind in GN_KINDS:
                obj.modifiers[MODIFIER_NAME][marker_input(obj, "Version")] = 0
            self.marker_collection.objects.link(obj)
            shown = self._markers[marker.key] = _ShownMarker(obj, marker.kind, marker.type, marker.geometry_key)
        elif shown.geometry_key != marker.geometry_key:
            self._remesh(shown, marker)
        self._set_look(shown, marker)

    def _remesh(self, shown: _ShownMarker, marker: LiveMarker) -> None:
        """The marker's new geometry on the data shown (a new data-block makes Blender rebuild the scene's
        relations): a text's new body; the points (and per-point colours) written in place when only they
        changed; else replay's mesh of the geometry."""
        mesh, geometry = shown.obj.data, marker.geometry
        points = np.ascontiguousarray(geometry.points, dtype=np.float32).reshape(-1, 3)
        colors = mesh.color_attributes.get(COLOR_ATTRIBUTE) if shown.kind != "text" else None
        if shown.kind == "text":
            mesh.body = geometry.text or " "  # as replay's text object
        elif (marker.type == shown.type and len(mesh.vertices) == len(points)
                and (geometry.colors is None) == (colors is None)):
            compat.set_vertex_positions(mesh, points.reshape(-1))
            if colors is not None:
                colors.data.foreach_set("color", np.ascontiguousarray(geometry.colors, dtype=np.float32).reshape(-1))
            mesh.update()
        else:
            shown.obj.data = geometries_mesh(marker.kind, MarkerGeometries.from_list([geometry]), mesh.name)
            shown.obj[MESH_COLORS_PROPERTY] = 0.0 if geometry.colors is None else 1.0
            if mesh.users == 0:
                bpy.data.meshes.remove(mesh)
        shown.type, shown.geometry_key = marker.type, marker.geometry_key

    def _set_look(self, shown: _ShownMarker, marker: LiveMarker) -> None:
        obj = shown.obj
        matrix = np.asarray(marker.matrix, dtype=np.float64)
        scale = np.asarray(marker.scale, dtype=np.float64).reshape(3)
        color = np.asarray(marker.color, dtype=np.float32).reshape(4)
        look = matrix.tobytes() + scale.tobytes() + color.tobytes()
        if look != shown.look:
            obj.matrix_world = Matrix(matrix.tolist())
            if shown.kind in ("text", "mesh"):
                obj.scale = object_scale(shown.kind, scale).tolist()
            elif shown.kind != "triangles":
                obj.modifiers[MODIFIER_NAME][marker_input(obj, "Scale")] = scale.tolist()
                obj.update_tag()
            obj.color = color.tolist()
            shown.look = look
        hidden = not marker.placed
        if obj.hide_viewport != hidden or obj.hide_render != hidden:
            obj.hide_viewport = obj.hide_render = hidden

    def _hide_marker(self, key: MarkerKey) -> None:
        shown = self._markers.get(key)
        if shown is not None:
            shown.obj.hide_viewport = shown.obj.hide_render = True

    def _remove_marker(self, key: MarkerKey) -> None:
        shown = self._markers.pop(key, None)
        if shown is not None:
            _remove_object(shown.obj)

    # -- displays ---------------------------------------------------------------------------------------------
    def display_objects(self, topic: str) -> list[Any]:
        """The objects showing display ``topic`` now (empty when it shows nothing)."""
        found = self._displays.get(topic)
        return [] if found is None else list(found[2])

    def _show_display(self, track: Any) -> None:
        collection, shown, objects = self._displays.get(track.topic, (None, None, []))
        if collection is None:
            collection = bpy.data.collections.new(track.collection_name)
            self.collection.children.link(collection)
        update = DISPLAY_UPDATERS.get(track.kind)
        if not (objects and shown.kind == track.kind and update is not None and update(shown, track, objects)):
            _empty_collection(collection)  # a ghost robot's links and collections, a camera's data, too
            objects = apply_display(track, collection)
        self._displays[track.topic] = (collection, track, objects)

    def _clear_display(self, topic: str) -> None:
        collection = self._displays.get(topic, (None, None, []))[0]
        if collection is not None:
            _empty_collection(collection)
            self._displays[topic] = (collection, None, [])

    def remove(self) -> None:
        """Delete every live object, the collection and the meshes only they used."""
        if self.robot is not None:
            self.robot.remove()
            self.robot = None
        for key in list(self._markers):
            self._remove_marker(key)
        for topic in list(self._displays):
            self._clear_display(topic)
        self._displays.clear()
        _remove_collection(self.collection)


def scene_picture_camera(scene: Any) -> PictureCamera | None:
    """``scene``'s camera as a :class:`~apollo_blender_core.planning.picture.PictureCamera`: where it is, its lens,
    sensor and the scene's render resolution (None without a perspective camera)."""
    cam = scene.camera
    if cam is None or cam.type != "CAMERA" or cam.data.type != "PERSP":
        return None
    M = np.array(cam.matrix_world, dtype=np.float64)
    R = M[:3, :3] / np.linalg.norm(M[:3, :3], axis=0)  # columns: image right, image up, back (scale left out)
    percent = scene.render.resolution_percentage / 100
    resolution = (max(1, round(scene.render.resolution_x * percent)),
                  max(1, round(scene.render.resolution_y * percent)))
    placement = CameraPlacement(M[:3, 3].copy(), R, matrix_to_quaternion_wxyz(R), 1.0, 1.0,
                                float(cam.data.clip_start), float(cam.data.clip_end))
    return PictureCamera(placement, resolution, float(cam.data.lens), float(cam.data.sensor_width))


def _remove_object(obj: Any) -> None:
    """Delete ``obj`` and what only it used: its data (mesh, curve, camera, ...), their materials and images."""
    data = obj.data
    materials = {slot.material for slot in obj.material_slots if slot.material is not None}
    bpy.data.objects.remove(obj, do_unlink=True)
    unused = []
    if data is not None and data.users == 0:
        materials.update(m for m in getattr(data, "materials", ()) if m is not None)
        unused.append(data)
    bpy.data.batch_remove(unused)
    for material in materials:
        if material.users == 0:
            tree = material.node_tree
            images = {node.image for node in tree.nodes if getattr(node, "image", None) is not None} if tree else set()
            bpy.data.materials.remove(material)
            bpy.data.batch_remove([image for image in images if image.users == 0])


def _empty_collection(collection: Any) -> None:
    """Delete every object and child collection in ``collection`` (and what only they used); keep it."""
    for child in list(collection.children):
        _remove_collection(child)
    for obj in list(collection.objects):
        _remove_object(obj)


def _remove_collection(collection: Any) -> None:
    _empty_collection(collection)
    bpy.data.collections.remove(collection)
