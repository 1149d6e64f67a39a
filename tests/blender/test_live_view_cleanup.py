"""A live view that rebuilds or clears a display leaves nothing behind: a new plan's ghost robots replace the old
ones (their link objects and collections go too), and a cleared camera takes its camera data, materials and image
with it, so a long live session neither shows stale objects nor grows in memory."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, frames, moving_lookup  # noqa: E402
from support.robots import ARM_URDF  # noqa: E402
from test_bpy_displays_camera_updates import camera_tracks  # noqa: E402

from apollo_blender_core.blender.live import LiveView  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.session.decode.trajectory import JOINT_TRAJECTORY_TYPE, JointTrajectoryMsg  # noqa: E402
from apollo_blender_core.urdd.robots import load_robot  # noqa: E402

DATA = ("objects", "meshes", "materials", "images", "cameras", "collections")


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


@dataclass
class Frame:
    """The part of a live frame that carries displays (no robot, no markers)."""

    displays: Mapping[str, Any]
    removed_displays: Sequence[str] = ()
    robot: Any = None
    robot_version: int = 0
    q: Any = None
    T_fixed_root: Any = field(default_factory=lambda: np.eye(4))
    markers: Mapping[Any, Any] = field(default_factory=dict)
    changed_markers: Sequence[Any] = ()
    removed_markers: Sequence[Any] = ()

    @property
    def changed_displays(self) -> list[str]:
        return list(self.displays)


def counts() -> dict[str, int]:
    return {name: len(getattr(bpy.data, name)) for name in DATA}


def plan_track(robot: Any, seed: int) -> Any:
    rng = np.random.default_rng(seed)
    plan = JointTrajectoryMsg("", 0, ("elbow", "shoulder", "wrist"), np.round(np.linspace(0, 0.6, 7) * S).astype(
        np.int64), rng.uniform(-2, 2, (7, 3)), None)
    stamps, numbers = frames(10, 1.0)
    (track,) = plan_displays([DisplayMessages("/planned", JOINT_TRAJECTORY_TYPE, np.array([0]), [plan])], stamps,
                             numbers, "world", moving_lookup, 0, DisplayOptions(trajectory_ghosts=4), robot)
    return track


def test_a_new_plan_replaces_the_ghost_robots_and_leaves_no_objects_behind() -> None:
    robot = load_robot(ARM_URDF)
    view = LiveView()
    view.apply(Frame({"/planned": plan_track(robot, 1)}))
    collection = bpy.data.collections["displays/planned"]
    one_plan = counts()
    ghosts = {child.name for child in collection.children}
    assert len(ghosts) == 4 and one_plan["objects"] > 4
    for seed in (2, 3, 4):
        view.apply(Frame({"/planned": plan_track(robot, seed)}))
        assert counts() == one_plan
        assert len(collection.children) == 4
    view.apply(Frame({}, removed_displays=["/planned"]))
    assert len(collection.children) == 0
    assert {name: n for name, n in counts().items() if name != "collections"} == dict.fromkeys(DATA[:-1], 0)


def test_a_cleared_camera_takes_its_camera_data_materials_and_image_along() -> None:
    before = counts()
    tracks = camera_tracks(64, 48, 500.0, [0.5], [0.5])
    view = LiveView()
    view.apply(Frame({"/t": tracks["images"], "/camera_info": tracks["camera"]}))
    shown = counts()
    assert shown["cameras"] == before["cameras"] + 1 and shown["images"] == before["images"] + 1
    view.apply(Frame({}, removed_displays=["/t", "/camera_info"]))
    after = counts()
    for name in ("objects", "meshes", "materials", "images", "cameras"):
        assert after[name] == before[name], name
    view.remove()
    assert counts() == before
