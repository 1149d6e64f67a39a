"""Apply a live frame to the scene: :class:`LiveView` poses a robot and draws markers from ready arrays.

The frame comes from the ROS side (``apollo_blender_ros.live``); this module reads only its arrays (see
:class:`LiveFrameLike`) and never touches ROS or a session. The robot is spawned with
:class:`~apollo_blender_core.blender.robot.ChainBlender` and posed through the same joint channels a replay keys
(``set_state``), its base pose on the root empty; a new ``robot_version`` respawns it. Each marker is one object
in the collection ``<collection>/markers``: cubes, spheres and cylinders share one unit mesh per shape placed by
the object's matrix; lines, points, triangles and arrows get a mesh of their own, rewritten only when its points
change; text and mesh resources show as empties at their pose. Nothing is keyed.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import bpy
import numpy as np
from mathutils import Matrix

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.mesh import mesh_from_data
from apollo_blender_core.model.meshes import MeshData
from apollo_blender_core.planning.unit_meshes import unit_primitive

LIVE_COLLECTION = "live"
MARKER_PROPERTY = "apollo_live_marker"


class LiveMarkerLike(Protocol):
    @property
    def key(self) -> tuple[str, str, int]: ...
    @property
    def shape(self) -> str | None: ...
    @property
    def geometry(self) -> Any: ...  # points (n, 3), edges (m, 2) or None, faces (k, 3) or None, text, mesh_resource
    @property
    def color(self) -> Any: ...  # linear RGBA (4,)
    @property
    def matrix(self) -> Any: ...  # (4, 4) in the fixed frame
    @property
    def placed(self) -> bool: ...


class LiveFrameLike(Protocol):
    """What :meth:`LiveView.apply` reads of a frame (``apollo_blender_ros.live.mirror.LiveFrame``)."""

    @property
    def robot(self) -> Any: ...  # .robot (model) and .chain (URDD chain or None), or None
    @property
    def robot_version(self) -> int: ...
    @property
    def q(self) -> Any: ...  # (num_dofs,) or None
    @property
    def T_fixed_root(self) -> Any: ...  # (4, 4)
    @property
    def markers(self) -> Mapping[tuple[str, str, int], LiveMarkerLike]: ...
    @property
    def changed_markers(self) -> Sequence[tuple[str, str, int]]: ...
    @property
    def removed_markers(self) -> Sequence[tuple[str, str, int]]: ...


class LiveView:
    """The live objects of one scene, in the collection ``name`` (created, or emptied if it exists)."""

    def __init__(self, name: str = LIVE_COLLECTION, *, scene: Any = None) -> None:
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
        self._markers: dict[tuple[str, str, int], tuple[Any, Any]] = {}  # key -> (object, points shown)
        self._unit_meshes: dict[str, Any] = {}

    def apply(self, frame: LiveFrameLike, *, evaluate: bool = True) -> int:
        """Show ``frame``; returns the wall time (ns) when every matrix was set (and, with ``evaluate``, the
        scene's world matrices updated, as a redraw would)."""
        if frame.robot_version != self.robot_version:
            self._respawn(frame.robot)
            self.robot_version = frame.robot_version
        if self.robot is not None and frame.q is not None:
            self.robot.set_state(frame.q)
            self.robot.set_base_pose(frame.T_fixed_root)
        for key in frame.removed_markers:
            self._remove_marker(key)
        for key in frame.changed_markers:
            self._show_marker(frame.markers[key])
        if evaluate:
            bpy.context.view_layer.update()
        return time.time_ns()

    def _respawn(self, source: Any) -> None:
        from apollo_blender_core.blender.robot import ChainBlender

        if self.robot is not None:
            self.robot.remove()
            self.robot = None
        if source is not None:
            spawn_from = source.chain if source.chain is not None else source.robot
            self.robot = ChainBlender.spawn(spawn_from, collection=self.collection)

    # -- markers ----------------------------------------------------------------------------------------------
    def marker_object(self, key: tuple[str, str, int]) -> Any:
        """The object showing marker ``key`` (None when it is not shown)."""
        found = self._markers.get(key)
        return None if found is None else found[0]

    def _show_marker(self, marker: LiveMarkerLike) -> None:
        shown = self._markers.get(marker.key)
        obj = None if shown is None else shown[0]
        if obj is not None and (obj.get("apollo_shape", "") != (marker.shape or "") or obj.type != self._type(marker)):
            self._remove_marker(marker.key)
            obj = None
        if obj is None:
            obj = bpy.data.objects.new(f"marker:{marker.key[0]}:{marker.key[1]}:{marker.key[2]}", self._data(marker))
            obj[MARKER_PROPERTY] = f"{marker.key[0]} {marker.key[1]} {marker.key[2]}"
            obj["apollo_shape"] = marker.shape or ""
            if obj.data is None:
                obj.empty_display_size = 0.05
            self.marker_collection.objects.link(obj)
            points = None if marker.shape is not None else np.asarray(marker.geometry.points)
        else:
            points = shown[1] if shown is not None else None
            if marker.shape is None and obj.data is not None:
                points = self._update_points(obj, marker, points)
        obj.matrix_world = Matrix(np.asarray(marker.matrix, dtype=np.float64).tolist())
        obj.color = [float(c) for c in np.asarray(marker.color).reshape(4)]
        obj.hide_viewport = obj.hide_render = not marker.placed
        self._markers[marker.key] = (obj, points)

    @staticmethod
    def _type(marker: LiveMarkerLike) -> str:
        if marker.shape is None and (marker.geometry.text or marker.geometry.mesh_resource):
            return "EMPTY"
        return "MESH"

    def _data(self, marker: LiveMarkerLike) -> Any:
        if marker.shape is not None:
            mesh = self._unit_meshes.get(marker.shape)
            if mesh is None:
                unit = unit_primitive(marker.shape)
                data: Any = MeshData(unit.vertices, unit.faces)
                mesh = mesh_from_data(data, f"live:{marker.shape}")
                self._unit_meshes[marker.shape] = mesh
            return mesh
        if self._type(marker) == "EMPTY":
            return None
        return _marker_mesh(marker.geometry, f"live:{marker.key[1]}:{marker.key[2]}")

    def _update_points(self, obj: Any, marker: LiveMarkerLike, shown: Any) -> Any:
        geometry = marker.geometry
        points = np.asarray(geometry.points)
        if shown is not None and shown.shape == points.shape and np.array_equal(shown, points):
            return shown
        mesh = obj.data
        same_topology = len(mesh.vertices) == len(points) and geometry.faces is None
        if same_topology and geometry.edges is not None and len(mesh.edges) == len(geometry.edges):
            compat.set_vertex_positions(mesh, np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
            mesh.update()
        else:
            obj.data = _marker_mesh(geometry, mesh.name)
            if mesh.users == 0:
                bpy.data.meshes.remove(mesh)
        return points

    def _remove_marker(self, key: tuple[str, str, int]) -> None:
        shown = self._markers.pop(key, None)
        if shown is None:
            return
        obj = shown[0]
        mesh = obj.data if obj.type == "MESH" and obj.get("apollo_shape", "") == "" else None
        bpy.data.objects.remove(obj, do_unlink=True)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)

    def remove(self) -> None:
        """Delete every live object, the collection and the meshes only they used."""
        if self.robot is not None:
            self.robot.remove()
            self.robot = None
        for key in list(self._markers):
            self._remove_marker(key)
        _remove_collection(self.collection)
        for mesh in self._unit_meshes.values():
            if mesh.users == 0:
                bpy.data.meshes.remove(mesh)
        self._unit_meshes.clear()


def _marker_mesh(geometry: Any, name: str) -> Any:
    """A mesh of a marker's points with its edges (lines) or faces (triangles, arrows); points alone otherwise."""
    points = np.ascontiguousarray(np.asarray(geometry.points, dtype=np.float32).reshape(-1, 3))
    if geometry.faces is not None:
        data: Any = MeshData(points.astype(np.float64), np.asarray(geometry.faces, dtype=np.int64))
        return mesh_from_data(data, name)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(points))
    compat.set_vertex_positions(mesh, points.reshape(-1))
    if geometry.edges is not None and len(geometry.edges):
        edges = np.ascontiguousarray(geometry.edges, dtype=np.int32).reshape(-1)
        mesh.edges.add(len(edges) // 2)
        mesh.edges.foreach_set("vertices", edges)
    mesh.update()
    return mesh


def _remove_collection(collection: Any) -> None:
    for child in list(collection.children):
        _remove_collection(child)
    for obj in list(collection.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    bpy.data.collections.remove(collection)
