"""The replay look's ground on real robots: at z = 0 of the fixed frame (RViz's grid), its height an option, and the
Workbench look that shows it light under the robot."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from conftest import shared_data  # noqa: E402

from apollo_blender_core.blender import compat  # noqa: E402
from apollo_blender_core.blender import scene as scene_helpers  # noqa: E402
from apollo_blender_core.blender.replay import frame_and_light  # noqa: E402
from apollo_blender_core.blender.robot import ChainBlender  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402
from apollo_blender_core.planning.framing import Framing  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _demo_ur5e() -> ChainBlender:
    from apollo_blender_core.errors import URDFError
    from apollo_blender_ros.demo.robot import find_demo_urdf

    try:
        urdf = find_demo_urdf("ur5e")
    except URDFError as exc:
        pytest.skip(str(exc))
    return ChainBlender.spawn(urdf)


def _turtlebot3() -> ChainBlender:
    description = shared_data("urdf", "turtlebot3_burger", "turtlebot3_description")
    return ChainBlender.spawn(description / "urdf" / "turtlebot3_burger.urdf",
                              package_paths={"turtlebot3_description": description})


def _light(robot: ChainBlender, **options: Any) -> tuple[Any, np.ndarray]:
    points = scene_helpers.world_bounding_points(robot)
    framing = Framing(points=points, start_points=points, frame_numbers=np.array([1]))
    frame_and_light(bpy.context.scene, framing, **options)
    return bpy.data.objects.get(scene_helpers.GROUND_NAME), points


@pytest.mark.parametrize("spawn", [_demo_ur5e, _turtlebot3], ids=["ur5e", "turtlebot3"])
def test_ground_is_at_the_fixed_frames_zero_not_under_the_lowest_vertex(spawn: Any) -> None:
    ground, points = _light(spawn())
    assert ground is not None
    assert ground.location.z == pytest.approx(0.0, abs=1e-9)
    lo, hi = points.min(axis=0), points.max(axis=0)
    # the ground lies under the subject, and is not what the camera fits
    assert lo[0] <= ground.location.x <= hi[0] and lo[1] <= ground.location.y <= hi[1]


def test_the_ur5e_hangs_a_cable_below_its_mounting_plane() -> None:
    """Why the ground may not follow the lowest vertex: the UR5e's cable mesh reaches well below z = 0."""
    _, points = _light(_demo_ur5e())
    assert points[:, 2].min() < -0.1


def test_ground_height_is_an_option_and_can_be_dropped() -> None:
    robot = _turtlebot3()
    ground, _ = _light(robot, ground_z=0.25)
    assert ground.location.z == pytest.approx(0.25)
    bpy.data.objects.remove(ground, do_unlink=True)
    ground, _ = _light(robot, ground_z=None)
    assert ground is None


def test_workbench_look_shows_mesh_colours_only_when_every_object_has_them() -> None:
    description = shared_data("urdf", "ur5", "ur_description")
    robot = ChainBlender.spawn(description / "urdf" / "ur5.urdf", package_paths={"ur_description": description})
    scene = bpy.context.scene
    _light(robot)
    compat.set_engine(scene, "WORKBENCH")
    scene_helpers.apply_look(scene, "draft")
    assert scene.display.shading.color_type == "VERTEX"  # the UR5's DAE colours and the ground's attribute
    assert scene.display.shading.light == "STUDIO"
    assert scene.display.render_aa == "FXAA"
    robot.set_color("plain", (0.05, 0.25, 0.9))
    robot.set_alpha("plain", 0.25)
    scene_helpers.apply_look(scene, "final")
    assert scene.display.shading.color_type == "OBJECT"  # plain colours live on obj.color
    assert scene.display.shading.light == "FLAT"  # translucent colours keep their hue
    assert scene.display.render_aa == "16"
    with pytest.raises(RenderError, match="unknown quality"):
        scene_helpers.apply_look(scene, "best")
