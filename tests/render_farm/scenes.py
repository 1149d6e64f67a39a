"""Tiny .blend scenes for the render farm tests and benchmark: Blender's default cube moving past the camera."""

from __future__ import annotations

from pathlib import Path


def write_moving_cube_scene(path: Path, *, frames: int = 12, step_m: float = 0.15,
                            color: tuple[float, float, float] = (0.1, 0.3, 0.9), fps: int = 24) -> Path:
    """Save a scene of ``frames`` frames in which the cube moves ``step_m`` along x per frame; returns ``path``."""
    import bpy  # only tests that render import this module

    bpy.ops.wm.read_factory_settings(use_empty=False)
    scene = bpy.context.scene
    cube = bpy.data.objects["Cube"]
    cube.color = (*color, 1.0)
    for frame in range(1, frames + 1):
        cube.location = (step_m * (frame - frames / 2), 0.0, 0.0)
        cube.keyframe_insert("location", frame=frame)
    scene.frame_start, scene.frame_end = 1, frames
    scene.render.fps, scene.render.fps_base = fps, 1.0
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path
