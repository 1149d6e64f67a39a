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
from apollo_blender_core.blender.replay_scene import frame_and_light  # noqa: E402
from apollo_blender_core.blender.robot_objects import ChainBlender  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402
from apollo_blender_core.planning.framing import Framing  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _demo_ur5e() -> ChainBlender:
    from apollo_blender_core.errors import URDFError
    from apollo_blender_ros.demo.demo_robot import find_demo_urdf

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


def _ground_pixel(pixels: np.ndarray, scene: Any, point: tuple[float, float, float]) -> np.ndarray:
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    co = world_to_camera_view(scene, scene.camera, Vector(point))
    h, w = pixels.shape[:2]
    return pixels[int(co.y * h), int(co.x * w), :3]


def test_workbench_ground_is_light_and_shows_the_shadow_of_what_stands_on_it(tmp_path: Any) -> None:
    """A red box on the ground seen from above at the preview quality: the open ground is light (not the mid-grey of
    an upward face under the studio light), a ring of ground around the box holds a clearly darker (shadowed) grey,
    and the box's red stays red."""
    from blender_images import image_pixels

    from apollo_blender_core.blender import render

    try:
        render.probe_engine("WORKBENCH")
    except RenderError as exc:
        pytest.skip(f"Workbench cannot render on this machine: {exc}")
    scene = bpy.context.scene
    mesh = bpy.data.meshes.new("box")
    corners = [(x, y, z) for x in (-0.2, 0.2) for y in (-0.2, 0.2) for z in (0.0, 0.4)]
    mesh.from_pydata(corners, [], [(0, 1, 3, 2), (4, 6, 7, 5), (0, 2, 6, 4), (1, 5, 7, 3), (0, 4, 5, 1),
                                   (2, 3, 7, 6)])
    box = bpy.data.objects.new("box", mesh)
    box.color = (0.8, 0.05, 0.05, 1.0)
    scene.collection.objects.link(box)
    scene_helpers.add_ground_plane(box, size=2.0)
    scene_helpers.set_world_color(scene_helpers.PAPER_BACKGROUND_RGB)
    scene_helpers.frame_camera(points=[(-0.7, -0.7, 0.0), (0.7, 0.7, 0.4)], elevation_deg=80.0, resolution=(96, 64))
    out = render.render_still(tmp_path / "box", resolution=(96, 64), samples=1, quality="preview")
    pixels = image_pixels(out)
    open_ground = _ground_pixel(pixels, scene, (0.6, -0.55, 0.0))
    assert open_ground.min() > 0.75, f"the open ground is {open_ground}, not light"
    ring = [_ground_pixel(pixels, scene, (0.3 * np.cos(a), 0.3 * np.sin(a), 0.0))
            for a in np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)]
    grey_ring = [p for p in ring if np.ptp(p) < 0.06]  # ground pixels, not the box's red
    assert grey_ring, "the box covers the whole ring around it"
    darkest = min(float(p.mean()) for p in grey_ring)
    assert darkest < open_ground.mean() - 0.12, f"no shadow beside the box: darkest ring grey {darkest:.2f}"
    top = _ground_pixel(pixels, scene, (0.0, 0.0, 0.4))
    assert top[0] > top[1] + 0.3, f"the box's top lost its red: {top}"


def test_a_draft_leaves_out_workbench_shadows_and_a_preview_keeps_them() -> None:
    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    shadows = {}
    for quality in ("draft", "preview", "final"):
        scene_helpers.apply_look(scene, quality)
        shadows[quality] = scene.display.shading.show_shadows
    assert shadows == {"draft": False, "preview": True, "final": True}
