"""A trail in Blender (real bpy): one object carrying ``apollo_trail``, whose evaluated tube passes through the
planned positions reached so far, and nothing beyond them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.drive_session import write_drive

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from apollo_blender_core.blender.displays.lines import TRAIL_PROPERTY  # noqa: E402
from apollo_blender_core.blender.geometry_nodes import TUBE_SECTIONS  # noqa: E402
from apollo_blender_core.blender.replay_scene import apply_scene_plan  # noqa: E402
from apollo_blender_core.planning.scene_plan import plan_scene  # noqa: E402
from apollo_blender_core.planning.trails import TRAIL_KIND  # noqa: E402


def evaluated_ring_centres(obj: Any, frame: int) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    M = np.array(obj.matrix_world)
    world = co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    return world.reshape(-1, TUBE_SECTIONS, 3).mean(axis=1)


def test_the_trail_object_grows_along_the_planned_path(tmp_path: Path) -> None:
    plan = plan_scene(write_drive(tmp_path / "drive.mcap"), cache_dir=tmp_path / "cache", look="none")
    (track,) = [t for t in plan.displays if t.kind == TRAIL_KIND]
    result = apply_scene_plan(plan)
    (obj,) = [o for o in result.scene.objects if TRAIL_PROPERTY in o]
    assert obj[TRAIL_PROPERTY] == "base_link" and obj.users_collection[0].name == "displays/trail/base_link"
    g = track.geometry
    ends = np.asarray(g.points, np.float64).reshape(-1, 2, 3)
    for frame in (result.frame_start + 30, result.frame_end):
        shown = np.asarray(g.start_frame) <= frame
        centres = evaluated_ring_centres(obj, frame)
        assert centres.shape[0] == 2 * int(shown.sum())  # every segment reached so far, none beyond
        far = np.linalg.norm(centres[:, None] - ends[shown].reshape(-1, 3)[None], axis=2).min(axis=1)
        assert far.max() < 1e-5
