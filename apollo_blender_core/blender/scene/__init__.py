"""Scene helpers, one module per concern: where the objects are (:mod:`.object_bounds`), a camera that frames chosen
objects over a frame range (:mod:`.camera_aim`), lighting presets (:mod:`.lighting`), a ground plane (a shadow
catcher in Cycles, :mod:`.ground_plane`), the world colour (:mod:`.world_color`), the look of each engine
(:mod:`.engine_looks`) and the scene as a file, emptied or saved as ``.blend`` (:mod:`.scene_file`).

The placement maths lives in :mod:`apollo_blender_core.planning.scene_geometry` (pure, tested without Blender).
"""

from __future__ import annotations

from apollo_blender_core.blender.scene.camera_aim import (
    MAX_FRAMING_SAMPLES,
    apply_picture_camera,
    frame_camera,
    place_camera,
    retarget_face_camera,
)
from apollo_blender_core.blender.scene.engine_looks import (
    QUALITIES,
    TRANSLUCENT_ALPHA,
    WORKBENCH_GROUND_GAIN,
    WORKBENCH_SHADOW_TRAVEL,
    WORKBENCH_STUDIO_EXPOSURE,
    apply_look,
)
from apollo_blender_core.blender.scene.ground_plane import (
    GROUND_NAME,
    GROUND_RGBA,
    GROUND_SIZE_FACTOR,
    add_ground_plane,
)
from apollo_blender_core.blender.scene.lighting import LIGHT_PROPERTY, add_lighting
from apollo_blender_core.blender.scene.object_bounds import rendered_objects, world_bounding_points
from apollo_blender_core.blender.scene.scene_file import clear_scene, save_blend
from apollo_blender_core.blender.scene.world_color import PAPER_AMBIENT, PAPER_BACKGROUND_RGB, set_world_color

__all__ = [
    "GROUND_NAME",
    "GROUND_RGBA",
    "GROUND_SIZE_FACTOR",
    "LIGHT_PROPERTY",
    "MAX_FRAMING_SAMPLES",
    "PAPER_AMBIENT",
    "PAPER_BACKGROUND_RGB",
    "QUALITIES",
    "TRANSLUCENT_ALPHA",
    "WORKBENCH_GROUND_GAIN",
    "WORKBENCH_SHADOW_TRAVEL",
    "WORKBENCH_STUDIO_EXPOSURE",
    "add_ground_plane",
    "add_lighting",
    "apply_look",
    "apply_picture_camera",
    "clear_scene",
    "frame_camera",
    "place_camera",
    "rendered_objects",
    "retarget_face_camera",
    "save_blend",
    "set_world_color",
    "world_bounding_points",
]
