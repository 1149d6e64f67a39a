"""Cameras in Blender: a ``camera`` track becomes a camera object keyed with its pose (constant between keys) and
lens settings that project like the CameraInfo's pinhole (see :mod:`apollo_blender_core.planning.displays.camera`);
a ``camera_image`` track becomes textured planes in that camera's frustum, one per kept image (:mod:`.maps`).

A live view shows a newer track on the same objects: the camera's lens, sensor, shift and pose set in place
(:func:`update_camera`), the image planes' corners and pixels rewritten (:func:`update_camera_images`).

Rendering through such a camera needs the scene's resolution and pixel aspect to be the camera's:
:func:`use_camera` sets them (the camera object carries them as custom properties).
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender import animation
from apollo_blender_core.blender.displays.maps import add_textured_planes, update_textured_planes
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz
from apollo_blender_core.planning.displays.camera import CameraModel
from apollo_blender_core.planning.displays.model import DisplayTrack

RESOLUTION_PROPERTY = "apollo_resolution"
PIXEL_ASPECT_PROPERTY = "apollo_pixel_aspect"
CLIP_START_M = 0.01
CLIP_END_M = 1000.0


def add_camera(name: str, model: CameraModel, frames: Any, T_world_camera: Any, collection: Any) -> Any:
    """A camera object projecting like ``model``, posed at ``T_world_camera (n, 4, 4)`` from each of ``frames``
    (n,) on (the first pose also before)."""
    data = bpy.data.cameras.new(name)
    data.type = "PERSP"
    data.sensor_fit = "HORIZONTAL"
    data.clip_start, data.clip_end = CLIP_START_M, CLIP_END_M
    obj = bpy.data.objects.new(name, data)
    collection.objects.link(obj)
    obj.rotation_mode = "QUATERNION"
    T = np.asarray(T_world_camera, dtype=np.float64).reshape(-1, 4, 4)
    keys = np.asarray(frames, dtype=np.float64).reshape(-1)
    _set_camera(obj, model, T[0])
    if keys.size > 1:
        animation.keyframe_channels(obj, "location", keys, T[:, :3, 3], interpolation="CONSTANT")
        animation.keyframe_channels(obj, "rotation_quaternion", keys, matrix_to_quaternion_wxyz(T[:, :3, :3]),
                                    interpolation="CONSTANT")
    return obj


def _set_camera(obj: Any, model: CameraModel, T_world_camera: np.ndarray) -> None:
    """Make camera object ``obj`` project like ``model`` and place it at ``T_world_camera (4, 4)`` (not keyed)."""
    data = obj.data
    data.sensor_width = model.sensor_width_mm
    data.lens = model.lens_mm
    data.shift_x, data.shift_y = model.shift_x, model.shift_y
    obj[RESOLUTION_PROPERTY] = [model.width, model.height]
    obj[PIXEL_ASPECT_PROPERTY] = [model.pixel_aspect_x, model.pixel_aspect_y]
    obj.location = T_world_camera[:3, 3].tolist()
    obj.rotation_quaternion = matrix_to_quaternion_wxyz(T_world_camera[:3, :3]).tolist()


def use_camera(scene: Any, camera: Any) -> None:
    """Render ``scene`` through ``camera`` (made by :func:`add_camera`): its resolution at 100 % and its pixel
    aspect."""
    if RESOLUTION_PROPERTY not in camera:
        raise ReplayError(f"object {camera.name!r} is not a camera made from a CameraInfo (no {RESOLUTION_PROPERTY})")
    scene.camera = camera
    scene.render.resolution_x, scene.render.resolution_y = (int(v) for v in camera[RESOLUTION_PROPERTY])
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = (float(v) for v in camera[PIXEL_ASPECT_PROPERTY])


def apply_camera(track: DisplayTrack, collection: Any) -> list[Any]:
    """A ``camera`` track: its camera object (none when no CameraInfo could be posed)."""
    geometry = track.geometry
    if geometry is None:
        return []
    return [add_camera(track.collection_name, geometry.model, geometry.frames, geometry.T_world_camera,
                       collection)]


def apply_camera_images(track: DisplayTrack, collection: Any) -> list[Any]:
    """A ``camera_image`` track: one textured plane per kept image."""
    if track.geometry is None:
        return []
    return add_textured_planes(track.collection_name, track.geometry.versions, collection)


def update_camera(shown: DisplayTrack, track: DisplayTrack, objects: list[Any]) -> bool:
    """Show ``track`` on the camera object :func:`apply_camera` made for ``shown``, in place, when both hold one
    pose (a live view's; keyed poses are applied anew)."""
    geometry = track.geometry
    if geometry is None or len(objects) != 1 or len(geometry.frames) != 1 or objects[0].animation_data is not None:
        return False
    _set_camera(objects[0], geometry.model, np.asarray(geometry.T_world_camera, dtype=np.float64)[0])
    return True


def update_camera_images(shown: DisplayTrack, track: DisplayTrack, objects: list[Any]) -> bool:
    """Show ``track``'s images on the planes :func:`apply_camera_images` made for ``shown``'s, in place (corners
    and pixels, a picture of another size rescaling its image), when they are as many on the same frame spans."""
    if shown.geometry is None or track.geometry is None:
        return False
    return update_textured_planes(shown, track, objects)
