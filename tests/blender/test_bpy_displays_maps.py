"""Map displays on real bpy: at frames around each message, exactly the version that replaced the one before is
visible, its quads lie between the plan's world corners at their texture coordinates and carry their cells' colours
(what Workbench shows), its packed texture holds the cells' colours (crisp, closest pixel) and survives saving and
reopening the .blend."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_scenes import S, T_world, frames, moving_lookup  # noqa: E402

from apollo_blender_core.blender.displays import apply_displays  # noqa: E402
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays  # noqa: E402
from apollo_blender_core.planning.displays.maps import cell_colors  # noqa: E402
from apollo_blender_core.session.decode.occupancy import OCCUPANCY_GRID_TYPE, OccupancyGrid  # noqa: E402

RNG = np.random.default_rng(3)


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def world_corners(obj: Any, frame: int) -> np.ndarray:
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    co = np.empty(len(evaluated.data.vertices) * 3, np.float32)
    evaluated.data.vertices.foreach_get("co", co)
    M = np.array(evaluated.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def texture_coordinates(obj: Any) -> np.ndarray:
    """(n, 2) texture coordinates of the mesh's vertices (each vertex is one face corner of one quad)."""
    mesh = obj.data
    uv = np.empty(2 * len(mesh.loops), np.float32)
    mesh.uv_layers[0].data.foreach_get("uv", uv)
    corners = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    out = np.empty((len(mesh.vertices), 2))
    out[corners] = uv.reshape(-1, 2)
    return out


def bilinear(corners: np.ndarray, uv: np.ndarray) -> np.ndarray:
    u, v = uv[:, :1], uv[:, 1:]
    return (1 - u) * (1 - v) * corners[0] + u * (1 - v) * corners[1] + u * v * corners[2] + (1 - u) * v * corners[3]


def visible(objects: list[Any], frame: int) -> list[str]:
    bpy.context.scene.frame_set(frame)
    return [o.name for o in objects if not o.hide_render and not o.hide_viewport]


def maps_scene(cells: list[np.ndarray], log_s: list[float], scheme: str = "map") -> tuple[Any, list[Any]]:
    T_origin = np.eye(4)
    T_origin[:3, 3] = (-1.0, 0.5, 0.02)
    grids = [OccupancyGrid("base", round((t - 0.1) * S), 0.1, c.shape[1], c.shape[0], T_origin, c.astype(np.int8), 0)
             for c, t in zip(cells, log_s, strict=True)]
    messages = DisplayMessages("/map", OCCUPANCY_GRID_TYPE, np.array([round(t * S) for t in log_s], np.int64), grids)
    stamps, numbers = frames(10, 3.0)
    (track,) = plan_displays([messages], stamps, numbers, "world", moving_lookup, 0,
                             DisplayOptions(map_color_scheme=scheme))
    collection = apply_displays([track])["/map"]
    return track, sorted(collection.objects, key=lambda o: o.name)


def test_each_map_replaces_the_one_before_at_its_frame() -> None:
    cells = [RNG.integers(-1, 101, (5, 8)) for _ in range(3)]
    track, objects = maps_scene(cells, [0.25, 1.0, 2.02])
    assert len(objects) == 3
    for frame, shown in ((1, None), (3, None), (4, 0), (10, 0), (11, 1), (21, 1), (22, 2), (31, 2)):
        names = visible(objects, frame)
        assert names == ([] if shown is None else [objects[shown].name]), frame
        if shown is not None:
            version = track.geometry.versions[shown]
            uv = texture_coordinates(objects[shown])
            assert uv.min() == 0.0 and uv.max() == 1.0
            np.testing.assert_allclose(world_corners(objects[shown], frame), bilinear(version.corners_world, uv),
                                       atol=1e-5)
            stamp = round(([0.25, 1.0, 2.02][shown] - 0.1) * S)
            origin = (T_world("base", stamp) @ np.array([-1.0, 0.5, 0.02, 1.0]))[:3]
            np.testing.assert_allclose(version.corners_world[0], origin, atol=1e-9)


def test_the_packed_texture_holds_the_cell_colours_crisp_and_survives_reopening(tmp_path: Path) -> None:
    cells = RNG.integers(-1, 101, (6, 9))
    cells[0, 0], cells[5, 8] = 0, 99
    _, (obj,) = maps_scene([cells], [0.2], scheme="costmap")
    material = obj.data.materials[0]
    texture = next(n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage")
    assert texture.interpolation == "Closest" and texture.image.packed_file is not None
    expected = cell_colors(cells.astype(np.int8), "costmap")  # row 0 of the grid = bottom row of the image
    # each quad's colour attribute is the colour of the cells it covers; transparent cells have no quad
    uv = texture_coordinates(obj).reshape(-1, 4, 2)
    centre = uv.mean(axis=1)
    column, row = (centre[:, 0] * 9).astype(int), (centre[:, 1] * 6).astype(int)
    attribute = obj.data.color_attributes.active_color
    assert attribute.name == "apollo_color"
    shown = np.empty(4 * len(obj.data.vertices), np.float32)
    attribute.data.foreach_get("color_srgb", shown)
    np.testing.assert_allclose(shown.reshape(-1, 4, 4)[:, 0] * 255.0, expected[row, column], atol=0.51)
    assert (expected[..., 3] > 0).sum() == round(sum((q[:, 0].ptp() * 9) for q in uv))
    names = (obj.name, texture.name)
    path = tmp_path / "map.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    image = bpy.data.objects[names[0]].data.materials[0].node_tree.nodes[names[1]].image
    assert tuple(image.size) == (9, 6) and image.packed_file is not None
    pixels = np.empty(9 * 6 * 4, np.float32)
    image.pixels.foreach_get(pixels)
    np.testing.assert_allclose(pixels.reshape(6, 9, 4) * 255.0, expected, atol=0.51)
    assert expected[0, 0, 3] == 0 and expected[5, 8].tolist() == [0, 255, 255, 255]
