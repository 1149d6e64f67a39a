"""The automatic camera of a replay with world displays (real bpy): every display object Blender evaluates, on
every frame, lies in the picture, and ``camera="robot"`` leaves the displays out of the framing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_session import write_display_session

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from apollo_blender_core.blender.replay_scene import apply_scene_plan  # noqa: E402
from apollo_blender_core.blender.scene import world_bounding_points  # noqa: E402
from apollo_blender_core.planning.picture import FRAME_MARGIN  # noqa: E402
from apollo_blender_core.planning.scene_geometry import CameraPlacement, lens_tangents, project_points  # noqa: E402
from apollo_blender_core.planning.scene_plan import plan_scene  # noqa: E402


def picture_extent(scene: Any, objects: Any, frames: Any = None) -> float:
    """The largest |x| or |y| (1 = the picture's edge) of ``objects``' evaluated boxes over ``frames`` (default:
    every frame), as the scene camera sees them."""
    frames = range(scene.frame_start, scene.frame_end + 1) if frames is None else frames
    corners = world_bounding_points(objects, frames, scene)
    M = np.array(scene.camera.matrix_world)
    seen_from = CameraPlacement(M[:3, 3], M[:3, :3], np.zeros(4), 0.0, 0.0, 0.0, 0.0)
    tx, ty = lens_tangents(scene.camera.data.lens, scene.camera.data.sensor_width, scene.render.resolution_x,
                           scene.render.resolution_y)
    return float(np.abs(project_points(corners, seen_from, tx, ty)).max())


def test_auto_camera_sees_every_display_on_every_frame(tmp_path: Path, monkeypatch: Any) -> None:
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    path = write_display_session(tmp_path / "displays.mcap")
    result = apply_scene_plan(plan_scene(path, camera="auto", look="none"))
    extent = picture_extent(result.scene, shown_displays(result))
    # all in the picture inside its margin (6 % of it on the tightest side), and not lost in the middle of it
    assert 0.7 < extent <= 1 - 2 * FRAME_MARGIN + 1e-3
    assert picture_extent(result.scene, result.built.robot_collections) <= 1 - 2 * FRAME_MARGIN + 1e-3
    robot_only = apply_scene_plan(plan_scene(path, camera="robot", look="none"))  # a fresh file
    assert picture_extent(robot_only.scene, shown_displays(robot_only)) > 1.0  # beyond the robot's framing


def shown_displays(result: Any) -> list[Any]:
    """The display collections that render (the CameraInfo topic's is a camera object)."""
    return [c for name, c in result.built.display_collections.items() if name != "/camera/camera_info"]


def test_frame_camera_fits_the_rendered_frame_inside_its_margin(tmp_path: Path, monkeypatch: Any) -> None:
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    path = write_display_session(tmp_path / "displays.mcap")
    result = apply_scene_plan(plan_scene(path, camera="frame", look="none", still=True, frames="-1"))
    last = [result.scene.frame_end]
    extent = picture_extent(result.scene, shown_displays(result), last)
    assert 0.8 < extent <= 1 - 2 * FRAME_MARGIN + 1e-3  # the last frame fills the picture to its margin
    assert picture_extent(result.scene, result.built.robot_collections, last) <= 1 - 2 * FRAME_MARGIN + 1e-3
    assert (result.scene.render.resolution_x, result.scene.render.resolution_y) == (1920, 1080)
