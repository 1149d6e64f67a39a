"""Sizes in pixels, rendered (real bpy): a point sized ``k`` px by the picture's camera model, at its own depth,
renders about ``k`` px wide, near or far, through the planned camera that the Blender side only applies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from blender_images import image_pixels  # noqa: E402

from apollo_blender_core.blender.displays import add_points, add_polyline  # noqa: E402
from apollo_blender_core.blender.render import render_still  # noqa: E402
from apollo_blender_core.blender.scene import apply_picture_camera, set_world_color  # noqa: E402
from apollo_blender_core.planning.picture import Size, plan_picture_camera  # noqa: E402

RESOLUTION = (320, 180)
DIAMETER_PX = 12.0


def blob_widths(pixels: np.ndarray, centres: np.ndarray, reach: int) -> list[float]:
    """The width in pixels of the blob around each of ``centres`` (x right, y down): from the first to the last
    pixel of its row, within ``reach`` of it, that is not the white background (a highlight inside the sphere may
    be white too)."""
    drawn = pixels[..., :3].mean(axis=-1) < 0.99
    height = pixels.shape[0]
    widths = []
    for x, y in centres:
        row = drawn[height - 1 - round(y - 0.5)]  # Blender's image rows start at the bottom
        column = round(x - 0.5)
        found = np.flatnonzero(row[column - reach:column + reach + 1])
        assert found.size, f"nothing drawn near ({x:.1f}, {y:.1f})"
        widths.append(float(found[-1] - found[0] + 1))
    return widths


def test_a_point_sized_in_pixels_renders_that_many_pixels_wide(tmp_path: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    set_world_color((1.0, 1.0, 1.0))
    # three points, the far one over twice as deep as the near one, framed by the planned camera
    points = np.array([[3.0, -1.0, 0.5], [0.0, 0.0, 0.0], [-8.0, 4.0, 0.0]])
    camera = plan_picture_camera(points, RESOLUTION, margin=0.15)
    depths = camera.depths(points)
    assert depths.max() > 2 * depths.min()
    radii = []
    for k, point in enumerate(points):
        radius = camera.size_m(Size(DIAMETER_PX, "px"), [point, point]) / 2
        radii.append(radius)
        add_points(point[None], colors=(0.0, 0.0, 0.0, 1.0), radius=radius, name=f"point{k}")
    assert max(radii) > 2 * min(radii)  # the same pixels are more metres far away
    apply_picture_camera(camera, bpy.context.scene)
    assert (bpy.context.scene.render.resolution_x, bpy.context.scene.render.resolution_y) == RESOLUTION
    out = render_still(tmp_path / "points.png", engine="workbench", resolution=RESOLUTION, quality="draft")
    widths = blob_widths(image_pixels(out), camera.pixels(points), reach=round(2 * DIAMETER_PX))
    np.testing.assert_allclose(widths, DIAMETER_PX, atol=2.0)


def test_a_line_sized_in_pixels_renders_that_many_pixels_thick(tmp_path: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    set_world_color((1.0, 1.0, 1.0))
    camera = plan_picture_camera(np.array([[-3.0, -3, 0], [3, 3, 1]]), RESOLUTION, margin=0.15)
    right = camera.placement.rotation[:, 0]  # image x: the line runs across the picture, its width is vertical
    centre = np.array([0.0, 0.0, 0.5])
    ends = np.stack([centre - 2 * right, centre + 2 * right])
    width_m = camera.size_m(Size(DIAMETER_PX, "px"), ends)
    add_polyline(ends, radius=width_m / 2, color=(0.0, 0.0, 0.0))
    apply_picture_camera(camera, bpy.context.scene)
    out = render_still(tmp_path / "line.png", engine="workbench", resolution=RESOLUTION, quality="draft")
    pixels = image_pixels(out)
    x, y = camera.pixels(centre[None])[0]
    column = pixels[::-1, round(x - 0.5), :3].mean(axis=-1) < 0.99  # top row first, as ``y`` counts
    found = np.flatnonzero(column[round(y) - 2 * round(DIAMETER_PX):round(y) + 2 * round(DIAMETER_PX)])
    assert found.size
    assert found[-1] - found[0] + 1 == pytest.approx(DIAMETER_PX, abs=2.0)
