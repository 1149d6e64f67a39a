"""The scene camera: aimed so chosen objects fill the picture over a frame range (:func:`frame_camera`), or placed as
a planned picture camera says (:func:`apply_picture_camera`). The placement maths lives in
:mod:`apollo_blender_core.planning.scene_geometry` (pure).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender.primitives import FACE_CAMERA_CONSTRAINT
from apollo_blender_core.blender.scene.object_bounds import world_bounding_points
from apollo_blender_core.errors import RenderError
from apollo_blender_core.planning.scene_geometry import frame_points, lens_tangents, view_direction

MAX_FRAMING_SAMPLES = 60


def _sample_frames(frame_range: tuple[int, int] | None) -> list[int] | None:
    if frame_range is None:
        return None
    start, end = int(frame_range[0]), int(frame_range[1])
    if end < start:
        raise RenderError(f"frame_range end {end} is before its start {start}")
    count = min(end - start + 1, MAX_FRAMING_SAMPLES)
    return sorted({round(float(f)) for f in np.linspace(start, end, count)})


def frame_camera(
    objects: Any = None,
    *,
    frame_range: tuple[int, int] | None = None,
    azimuth_deg: float = -50.0,
    elevation_deg: float = 22.0,
    direction: ArrayLike | None = None,
    lens_mm: float = 50.0,
    margin: float = 0.06,
    orthographic: bool = False,
    resolution: Sequence[int] | None = None,
    camera: Any | None = None,
    scene: Any | None = None,
    points: ArrayLike | None = None,
) -> Any:
    """Aim a camera so ``objects`` fill the picture on every frame of ``frame_range``; returns the camera object.

    Args:
        objects: objects, names, a collection, or a robot/primitive set (anything with ``.objects``); children
            are included. Default: every mesh in the scene.
        frame_range: ``(start, end)``: frame the union of the objects' extents over these frames (sampled).
        azimuth_deg, elevation_deg: viewing direction (from +x about +z; above the ground). Ignored when
            ``direction`` (subject -> camera vector) is given.
        lens_mm: focal length (36 mm sensor). ``orthographic`` uses an orthographic camera instead.
        margin: free border on the tightest side, as a fraction of the picture.
        resolution: ``(width, height)`` the picture will have (default: the scene's); sets the scene's.
        camera: reuse this camera object (default: the scene camera, created when missing).
        points: world points ``(n, 3)`` to frame instead of the objects' geometry (e.g. a replay's planned
            framing); ``objects`` and ``frame_range`` are then not used.
    """
    scene = scene or bpy.context.scene
    if resolution is not None:
        scene.render.resolution_x, scene.render.resolution_y = (int(v) for v in resolution)
    width = scene.render.resolution_x * scene.render.resolution_percentage // 100
    height = scene.render.resolution_y * scene.render.resolution_percentage // 100
    framed = (world_bounding_points(objects, _sample_frames(frame_range), scene) if points is None
              else np.asarray(points, dtype=np.float64).reshape(-1, 3))
    d = view_direction(azimuth_deg, elevation_deg) if direction is None else np.asarray(direction, dtype=float)
    cam = camera or scene.camera
    if cam is None:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
    data = cam.data
    data.sensor_fit = "AUTO"
    data.sensor_width = 36.0
    data.lens = float(lens_mm)
    tx, ty = lens_tangents(data.lens, data.sensor_width, width, height)
    placement = frame_points(framed, d, tan_half_x=tx, tan_half_y=ty, margin=margin)
    place_camera(cam, placement, orthographic=orthographic)
    scene.camera = cam
    retarget_face_camera(cam)
    return cam


def place_camera(cam: Any, placement: Any, *, orthographic: bool = False) -> None:
    """Put ``cam`` where a planned :class:`~apollo_blender_core.planning.scene_geometry.CameraPlacement` says."""
    data = cam.data
    cam.rotation_mode = "QUATERNION"
    cam.rotation_quaternion = [float(v) for v in placement.rotation_wxyz]
    cam.location = [float(v) for v in placement.location]
    if orthographic:
        data.type = "ORTHO"
        data.ortho_scale = placement.ortho_scale
        cam.location = [float(v) for v in placement.location + placement.rotation[:, 2] * placement.distance]
    else:
        data.type = "PERSP"
    data.clip_start = placement.clip_start
    data.clip_end = placement.clip_end + (placement.distance if orthographic else 0.0)


def apply_picture_camera(picture: Any, scene: Any | None = None) -> Any:
    """The scene camera (created when missing) as a planned
    :class:`~apollo_blender_core.planning.picture.PictureCamera` says: placement, lens, sensor, and the scene's
    resolution set to the picture's; returns the camera object."""
    scene = scene or bpy.context.scene
    cam = scene.camera
    if cam is None:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
    scene.render.resolution_x, scene.render.resolution_y = (int(v) for v in picture.resolution)
    scene.render.resolution_percentage = 100
    cam.data.sensor_fit = "AUTO"
    cam.data.sensor_width = float(picture.sensor_mm)
    cam.data.lens = float(picture.lens_mm)
    place_camera(cam, picture.placement)
    scene.camera = cam
    retarget_face_camera(cam)
    return cam


def retarget_face_camera(camera: Any) -> None:
    """Point every face-camera constraint (text labels, billboards) at ``camera``."""
    for obj in bpy.data.objects:
        constraint = obj.constraints.get(FACE_CAMERA_CONSTRAINT)
        if constraint is not None:
            constraint.target = camera
