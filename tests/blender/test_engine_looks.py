"""What each engine shows, read back from rendered pixels: one Workbench picture shows every colour source (an
object's colour, per-point colours, a path's colour, an arrow's colour, a map's cells), Workbench, EEVEE and Cycles
agree on the background and the colours of one scene, and points are solid spheres (the centre as coloured as the
rim)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from blender_images import image_pixels  # noqa: E402
from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

from apollo_blender_core.blender import render  # noqa: E402
from apollo_blender_core.blender import scene as scene_helpers  # noqa: E402
from apollo_blender_core.blender.attribute_colors import FADE_INPUT, OBJECT_COLOR_MODIFIER  # noqa: E402
from apollo_blender_core.blender.displays import add_arrows, add_points, add_polyline  # noqa: E402
from apollo_blender_core.blender.displays.maps import add_textured_plane  # noqa: E402
from apollo_blender_core.blender.geometry_nodes import input_identifier  # noqa: E402
from apollo_blender_core.blender.primitives import BlenderCubeSet, flush_primitives  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402
from apollo_blender_core.planning.displays.maps import TexturedPlane  # noqa: E402

ALWAYS = (-(2**31), 2**31 - 1)
BLUE, RED, GREEN, YELLOW = (0.1, 0.3, 0.9), (0.9, 0.1, 0.1), (0.1, 0.75, 0.1), (0.9, 0.7, 0.0)
UNKNOWN_SRGB = (0x70, 0x89, 0x86)
#: where each source shows, in world coordinates
PLACES = {"cube": (0.0, 0.0, 0.5), "points": (0.75, 0.0, 0.34), "path": (-0.8, 0.0, 0.15),
          "arrow": (0.05, -0.75, 0.14), "map_black": (-0.1, 1.1, 0.01), "map_unknown": (-0.1, 0.72, 0.01),
          "ground": (0.9, 0.9, 0.0), "background": None}


def _engine_or_skip(engine: str) -> None:
    try:
        render.probe_engine(engine)
    except RenderError as exc:
        pytest.skip(f"{engine} cannot render on this machine: {exc}")


def build_scene(cube_alpha: float = 1.0) -> Any:
    """A blue cube (an object colour, of ``cube_alpha``), a grid of red points, a green path, a yellow arrow and a
    4 x 4 map (white, a black centre, a row of unknown cells) on the paper look's ground and white world."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cubes = BlenderCubeSet(1)
    cubes.set_cube_at_frame([0, 0, 0.25], [0, 0, 0], [0.5, 0.5, 0.5], 1, color=BLUE, alpha=cube_alpha)
    flush_primitives()
    grid = np.mgrid[0:5, 0:5].reshape(2, -1).T * 0.1
    add_points(np.c_[grid + np.array([0.55, -0.2]), np.full(len(grid), 0.3)], colors=RED, radius=0.045)
    add_polyline([[-0.8, -0.5, 0.1], [-0.8, 0.5, 0.1]], radius=0.05, color=GREEN)
    T = np.eye(4)[None]
    T[0, :3, 3] = (0.0, -0.75, 0.1)
    add_arrows(T, shaft_length=0.4, shaft_radius=0.04, head_length=0.15, head_radius=0.08, colors=YELLOW)
    cells = np.full((4, 4, 4), 255, np.uint8)
    cells[1:3, 1:3, :3] = 20
    cells[0, :, :3] = UNKNOWN_SRGB
    corners = np.array([[-0.6, 0.6, 0.01], [0.4, 0.6, 0.01], [0.4, 1.6, 0.01], [-0.6, 1.6, 0.01]])
    add_textured_plane("map", TexturedPlane(corners, cells, *ALWAYS), scene.collection)
    framed = np.r_[corners, [[0.9, -0.9, 0.0], [0.0, 0.0, 0.5], [-0.9, 0.0, 0.0]]]
    scene_helpers.frame_camera(points=framed, resolution=(160, 120), elevation_deg=55.0)
    scene_helpers.add_lighting("studio", points=framed)
    scene_helpers.add_ground_plane(points=framed)
    scene_helpers.set_world_color(scene_helpers.PAPER_BACKGROUND_RGB, scene_helpers.PAPER_AMBIENT)
    return scene


def colours_at_places(scene: Any, path: Path) -> dict[str, np.ndarray]:
    """The sRGB colour (0..1) the picture shows at each of :data:`PLACES` (a 3 x 3 median), the top-left corner for
    the background."""
    pixels = image_pixels(path)[..., :3]
    h, w = pixels.shape[:2]
    out = {}
    for name, point in PLACES.items():
        if point is None:
            y, x = h - 3, 2  # image rows start at the bottom
        else:
            co = world_to_camera_view(scene, scene.camera, Vector(point))
            y, x = int(co.y * h), int(co.x * w)
        out[name] = np.median(pixels[y - 1:y + 2, x - 1:x + 2].reshape(-1, 3), axis=0)
    return out


def render_scene(engine: str, tmp_path: Path, cube_alpha: float = 1.0) -> dict[str, np.ndarray]:
    scene = build_scene(cube_alpha)
    out = render.render_still(tmp_path / f"{engine.lower()}_{cube_alpha:g}.png", engine=engine, resolution=(160, 120),
                              samples={"WORKBENCH": 1, "EEVEE": 2, "CYCLES": 8}[engine], quality="draft")
    return colours_at_places(scene, out)


def assert_every_source_shows(seen: dict[str, np.ndarray], engine: str) -> None:
    r, g, b = seen["cube"]
    assert b > r + 0.3 and b > g + 0.15, f"{engine}: the cube's blue object colour shows as {seen['cube']}"
    r, g, b = seen["points"]
    assert r > g + 0.3 and r > b + 0.3, f"{engine}: the points' red shows as {seen['points']}"
    r, g, b = seen["path"]
    assert g > r + 0.3 and g > b + 0.3, f"{engine}: the path's green shows as {seen['path']}"
    r, g, b = seen["arrow"]
    assert min(r, g) > b + 0.4, f"{engine}: the arrow's yellow shows as {seen['arrow']}"
    assert seen["map_black"].max() < 0.2, f"{engine}: the map's black cells show as {seen['map_black']}"
    r, g, b = seen["map_unknown"]
    assert g > r + 0.04 and 0.25 < g < 0.7, f"{engine}: the map's unknown cells show as {seen['map_unknown']}"
    assert seen["background"].min() > 0.97, f"{engine}: the background is {seen['background']}, not white"


def test_workbench_shows_every_colour_source_in_one_picture(tmp_path: Path) -> None:
    _engine_or_skip("WORKBENCH")
    seen = render_scene("WORKBENCH", tmp_path)
    assert bpy.context.scene.display.shading.color_type == "VERTEX"
    assert_every_source_shows(seen, "WORKBENCH")


def test_a_translucent_object_fades_in_workbench_and_the_other_colours_still_show(tmp_path: Path) -> None:
    _engine_or_skip("WORKBENCH")
    solid = render_scene("WORKBENCH", tmp_path)
    seen = render_scene("WORKBENCH", tmp_path, cube_alpha=0.4)
    shading = bpy.context.scene.display.shading
    assert (shading.color_type, shading.light) == ("VERTEX", "STUDIO")  # the points' and map's colours carry data
    for place in ("points", "path", "arrow", "map_black", "map_unknown", "background"):
        np.testing.assert_allclose(seen[place], solid[place], atol=0.05, err_msg=place)
    # the cube opaque, its blue mixed with the white world by its alpha: lighter, still blue
    r, _, b = seen["cube"]
    assert b > r + 0.1 and seen["cube"].mean() > solid["cube"].mean() + 0.15, (seen["cube"], solid["cube"])
    scene = bpy.context.scene
    fade = input_identifier(bpy.data.node_groups[OBJECT_COLOR_MODIFIER], FADE_INPUT)
    cube = next(obj for obj in scene.objects if obj.name.startswith("CubeSet"))
    assert cube.modifiers[OBJECT_COLOR_MODIFIER][fade] == 1.0
    scene.render.engine = "CYCLES"  # Cycles draws the alpha itself: the fade is taken off
    scene_helpers.apply_look(scene, "draft")
    assert cube.modifiers[OBJECT_COLOR_MODIFIER][fade] == 0.0


def test_workbench_eevee_and_cycles_agree_on_one_scene(tmp_path: Path) -> None:
    engines = ["WORKBENCH", "CYCLES"]
    try:
        render.probe_engine("EEVEE")
        engines.append("EEVEE")
    except RenderError:
        pass  # the other two still have to agree
    _engine_or_skip("WORKBENCH")
    seen = {engine: render_scene(engine, tmp_path) for engine in engines}
    for engine, colours in seen.items():
        assert_every_source_shows(colours, engine)
        assert bpy.context.scene.view_settings.view_transform == "Standard"
        assert 0.6 < colours["ground"].min() < 0.97, f"{engine}: the ground is {colours['ground']}"
    for place in ("cube", "path", "arrow", "map_black", "ground", "background"):
        values = np.array([colours[place] for colours in seen.values()])
        spread = values.max(axis=0) - values.min(axis=0)
        shown = dict(zip(seen, values.round(2).tolist(), strict=True))
        assert spread.max() < 0.2, f"{place} differs between engines: {shown}"


@pytest.mark.parametrize("engine", ["CYCLES", "EEVEE"])
def test_a_large_point_is_solid_from_centre_to_rim(engine: str, tmp_path: Path) -> None:
    if engine == "EEVEE":
        _engine_or_skip("EEVEE")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    add_points([[0.0, 0.0, 0.5]], colors=GREEN, radius=0.2)
    framed = [[-0.5, -0.5, 0.0], [0.5, 0.5, 0.8]]
    scene_helpers.frame_camera(points=framed, resolution=(96, 96), elevation_deg=30.0)
    scene_helpers.add_lighting("studio", points=framed)
    scene_helpers.add_ground_plane(points=framed)
    scene_helpers.set_world_color(scene_helpers.PAPER_BACKGROUND_RGB, scene_helpers.PAPER_AMBIENT)
    out = render.render_still(tmp_path / "point.png", engine=engine, resolution=(96, 96), samples=8, quality="draft")
    pixels = image_pixels(out)[..., :3]
    centre = world_to_camera_view(scene, scene.camera, Vector((0.0, 0.0, 0.5)))
    cy, cx = int(centre.y * 96), int(centre.x * 96)
    rim = world_to_camera_view(scene, scene.camera, Vector((0.0, 0.0, 0.5 + 0.8 * 0.2)))  # 0.8 radii above
    ry, rx = int(rim.y * 96), int(rim.x * 96)
    for where, (y, x) in (("centre", (cy, cx)), ("rim", (ry, rx))):
        r, g, b = pixels[y, x]
        assert g > r + 0.25 and g > b + 0.25, f"{engine}: the point's {where} is {pixels[y, x]}, not green"
    # round, not a diamond: the points 0.55 radii along both of the picture's axes are inside the disc
    M = np.array(scene.camera.matrix_world)
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        point = np.array([0.0, 0.0, 0.5]) + 0.55 * 0.2 * (sx * M[:3, 0] + sy * M[:3, 1])
        co = world_to_camera_view(scene, scene.camera, Vector(point.tolist()))
        r, g, b = pixels[int(co.y * 96), int(co.x * 96)]
        assert g > r + 0.2 and g > b + 0.2, f"{engine}: the point is not round ({sx}, {sy}: {(r, g, b)})"
    saturation = [float(pixels[y, x, 1] - pixels[y, x, [0, 2]].max()) for y, x in ((cy, cx), (ry, rx))]
    assert saturation[0] > 0.6 * saturation[1], f"{engine}: the centre is paler than the rim: {saturation}"


def test_a_scene_without_a_world_renders_on_white(tmp_path: Path) -> None:
    _engine_or_skip("WORKBENCH")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    assert scene.world is None  # Blender would draw this background black
    add_polyline([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]], radius=0.05, color=GREEN)
    scene_helpers.frame_camera(points=[[-0.5, -0.2, 0.0], [0.5, 0.2, 0.1]], resolution=(64, 48))
    out = render.render_still(tmp_path / "bare.png", resolution=(64, 48), quality="draft")
    pixels = image_pixels(out)[..., :3]
    assert pixels[1, 1].min() > 0.97 and pixels[-2, -2].min() > 0.97, "the background is not white"
    assert (pixels[..., 1] > pixels[..., 0] + 0.3).any(), "the green path does not show"


def test_object_colours_alone_stay_in_workbench_object_mode_without_modifiers() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cubes = BlenderCubeSet(3)
    cubes.set_cubes(np.zeros((1, 3, 3)), [1], colors=[BLUE, RED, GREEN])
    flush_primitives()
    scene_helpers.add_ground_plane(points=[[-1, -1, 0], [1, 1, 1]])
    scene.render.engine = "BLENDER_WORKBENCH"
    scene_helpers.apply_look(scene, "draft")
    assert scene.display.shading.color_type == "OBJECT"
    assert not any(obj.modifiers for obj in scene.objects)
    add_points([[0.0, 0.0, 1.0]], colors=RED)  # a colour of its own: the Attribute mode, object colours brought there
    scene_helpers.apply_look(scene, "draft")
    assert scene.display.shading.color_type == "VERTEX"
    cube_objects = [obj for obj in scene.objects if obj.name.startswith("CubeSet")]
    assert len(cube_objects) == 3 and all(obj.modifiers.get(OBJECT_COLOR_MODIFIER) for obj in cube_objects)


def test_a_map_on_the_ground_casts_no_workbench_streaks(tmp_path: Path) -> None:
    """Workbench's shadow volume of a flat plane drew a dashed dark line on the ground along the plane's edges: the
    ground in a band just outside a (red) map lying on it is as light as the open ground."""
    _engine_or_skip("WORKBENCH")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cells = np.zeros((4, 4, 4), np.uint8)
    cells[...] = (220, 40, 40, 255)
    corners = np.array([[-0.6, -0.6, 0.01], [0.4, -0.6, 0.01], [0.4, 0.4, 0.01], [-0.6, 0.4, 0.01]])
    add_textured_plane("map", TexturedPlane(corners, cells, *ALWAYS), scene.collection)
    framed = [[-1.0, -1.0, 0.0], [1.0, 1.0, 0.2]]
    scene_helpers.frame_camera(points=framed, resolution=(320, 240), elevation_deg=55.0)
    scene_helpers.add_ground_plane(points=framed, size=3.0)
    scene_helpers.set_world_color(scene_helpers.PAPER_BACKGROUND_RGB, scene_helpers.PAPER_AMBIENT)
    out = render.render_still(tmp_path / "map.png", resolution=(320, 240), quality="preview")
    pixels = image_pixels(out)[..., :3]
    h, w = pixels.shape[:2]

    def at(x: float, y: float) -> np.ndarray:
        co = world_to_camera_view(scene, scene.camera, Vector((x, y, 0.0)))
        return pixels[int(co.y * h), int(co.x * w)]

    along = np.linspace(-0.55, 0.35, 40)
    band = [at(x, y) for x in np.linspace(0.4, 0.5, 12) for y in along]
    band += [at(x, y) for y in np.linspace(0.4, 0.5, 12) for x in along]
    ground = [p for p in band if p[0] - p[1] < 0.03]  # not the map's red (nor its anti-aliased edge)
    open_ground = float(np.median([at(0.8, y).mean() for y in along]))
    darkest = min(float(p.mean()) for p in ground)
    assert len(ground) > 0.5 * len(band) and darkest > open_ground - 0.05, \
        f"streaks beside the map: {darkest:.3f} on ground of {open_ground:.3f}"
