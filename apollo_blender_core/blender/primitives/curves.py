"""Curve-based primitives: text labels (one object per distinct string in use) and polyline trails.

Unlike the pooled mesh kinds their geometry is a curve datablock: a text's string cannot be animated, and a trail
grows by its keyed bevel end.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender.animation import keyframe_channel, keyframe_visibility
from apollo_blender_core.blender.materials import MESH_COLORS_PROPERTY, shared_material
from apollo_blender_core.blender.primitives.pool import (
    DEFAULT_COLOR,
    PRIMITIVE_PROPERTY,
    checked_rgba,
    new_collection,
)
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.primitives import exact_frame_visibility, trail_reveal

FACE_CAMERA_CONSTRAINT = "apollo_face_camera"
"""Name of the Copy Rotation constraint that turns a label to the scene camera."""


class BlenderTextSet:
    """Text labels. A text object's string cannot be animated, so one object exists per distinct string and
    primitive in use at once (strings shown again reuse their objects, which share one curve datablock).

    With ``face_camera`` (the default) each label copies the rotation of the scene camera, like RViz's
    TEXT_VIEW_FACING; :func:`apollo_blender_core.blender.scene.frame_camera` re-targets them to a new camera.
    """

    def __init__(self, *, name: str = "TextSet", color: ArrayLike = (0.05, 0.05, 0.05, 1.0),
                 face_camera: bool = True, collection: Any | None = None) -> None:
        self.default_color = checked_rgba(color, None, DEFAULT_COLOR, f"{name} default colour")
        self.collection = new_collection(name, collection)
        self.name: str = self.collection.name
        self.face_camera = face_camera
        self._curves: dict[str, Any] = {}
        self._objects: dict[str, list[Any]] = {}
        self._used: dict[tuple[str, int], int] = {}
        self._shown: dict[str, set[int]] = {}

    @property
    def objects(self) -> list[Any]:
        """Every text object of the set."""
        return [obj for objs in self._objects.values() for obj in objs]

    def _curve(self, text: str) -> Any:
        curve = self._curves.get(text)
        if curve is None:
            curve = bpy.data.curves.new(f"{self.name}_text", "FONT")
            curve.body = text
            curve.align_x = "CENTER"
            curve.align_y = "CENTER"
            curve.materials.append(shared_material())  # curves hold their own material slots
            self._curves[text] = curve
        return curve

    def _object_for(self, text: str, frame: int) -> Any:
        index = self._used.get((text, frame), 0)
        self._used[(text, frame)] = index + 1
        objs = self._objects.setdefault(text, [])
        if index < len(objs):
            return objs[index]
        obj = bpy.data.objects.new(f"{self.name}.{len(self.objects):03d}", self._curve(text))
        obj.rotation_mode = "QUATERNION"
        obj[PRIMITIVE_PROPERTY] = self.name
        obj[MESH_COLORS_PROPERTY] = 0.0
        obj["apollo_text"] = text
        obj.hide_render = True
        obj.hide_viewport = True
        if self.face_camera:
            constraint = obj.constraints.new("COPY_ROTATION")
            constraint.name = FACE_CAMERA_CONSTRAINT
            constraint.target = bpy.context.scene.camera
        self.collection.objects.link(obj)
        objs.append(obj)
        self._shown[obj.name] = set()
        return obj

    def set_text_at_frame(self, text: str, position: ArrayLike, frame: int, size: float = 0.1,
                          color: ArrayLike | None = None, alpha: float | None = None) -> Any:
        """Show ``text`` centred at ``position`` (m) on exactly ``frame``; ``size`` is the font size in metres."""
        if not isinstance(text, str) or not text:
            raise ReplayError(f"{self.name}: text must be a non-empty string, got {text!r}")
        if size <= 0:
            raise ReplayError(f"{self.name}: text size must be > 0 metres, got {size}")
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        if p.size != 3:
            raise ReplayError(f"{self.name}: position must be 3 numbers (metres), got {position!r}")
        frame = int(frame)
        obj = self._object_for(text, frame)
        rgba = checked_rgba(color, alpha, self.default_color, f"{self.name} text")
        shown = self._shown[obj.name]
        shown.add(frame)
        for index in range(3):
            keyframe_channel(obj, "location", index, [frame], [p[index]])
            keyframe_channel(obj, "scale", index, [frame], [size])
        for index in range(4):
            keyframe_channel(obj, "color", index, [frame], [rgba[index]])
        key_frames, key_visible = exact_frame_visibility(sorted(shown))
        keyframe_visibility(obj, key_frames, key_visible)
        return obj


class BlenderTrail:
    """A polyline drawn as a tube that grows along its points over time (one curve object per trail).

    ``points (T, 3)`` metres; with ``frames (T,)`` the tube reaches point ``k`` at ``frames[k]`` (keyed bevel end
    factor), without them it is drawn whole.
    """

    def __init__(self, points: ArrayLike, frames: ArrayLike | None = None, *, radius: float = 0.005,
                 color: ArrayLike = (0.9, 0.35, 0.05, 1.0), name: str = "Trail", collection: Any | None = None) -> None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ReplayError(f"{name}: points must have shape (T, 3) with T >= 2 (metres), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ReplayError(f"{name}: points contain NaN or inf")
        if radius <= 0:
            raise ReplayError(f"{name}: radius must be > 0 metres, got {radius}")
        curve = bpy.data.curves.new(name, "CURVE")
        curve.dimensions = "3D"
        curve.bevel_depth = float(radius)
        curve.bevel_resolution = 3
        curve.use_fill_caps = True
        curve.bevel_factor_mapping_end = "RESOLUTION"
        spline = curve.splines.new("POLY")
        spline.points.add(len(pts) - 1)
        co = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
        spline.points.foreach_set("co", co.astype(np.float32).reshape(-1))
        curve.materials.append(shared_material())  # curves hold their own material slots
        self.curve = curve
        self.object = bpy.data.objects.new(name, curve)
        self.object.color = [float(c) for c in checked_rgba(color, None, DEFAULT_COLOR, f"{name} colour")]
        self.object[PRIMITIVE_PROPERTY] = name
        self.object[MESH_COLORS_PROPERTY] = 0.0
        (collection or bpy.context.scene.collection).objects.link(self.object)
        self.points = pts
        if frames is not None:
            key_frames, factors = trail_reveal(frames, len(pts))
            keyframe_channel(curve, "bevel_factor_end", 0, key_frames, factors)
