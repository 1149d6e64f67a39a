"""Colour bars on stills: which displays get one, and pixel checks of the bar composited onto a PNG (its colours
top to bottom, its labels, its size from the picture's height, the picture around it untouched)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apollo_blender_core.model.colors import color_map_srgb
from apollo_blender_core.planning.displays import ColorScale, DisplayCounts, DisplayTrack
from apollo_blender_core.planning.legend import (
    LegendEntry,
    LegendLayout,
    composite_legend,
    format_value,
    legend_entries,
)

HEIGHT = ColorScale("height", "m", -0.5, 2.5, "turbo")
BACKGROUND = (205, 205, 205)  # grey: only the bar is saturated


needs_pillow = pytest.mark.skipif(importlib.util.find_spec("PIL") is None, reason="the legend is drawn with Pillow")


def png(tmp_path: Path, size: tuple[int, int], mode: str = "RGB", name: str = "still.png") -> Path:
    from PIL import Image

    path = tmp_path / name
    Image.new(mode, size, (*BACKGROUND, 255)[: len(mode)]).save(path)
    return path


def open_png(path: Path) -> Any:
    from PIL import Image

    return Image.open(path)


def bar_column(pixels: np.ndarray) -> tuple[int, np.ndarray]:
    """The x of the column through the middle of the bar, and the rows of the bar there: coloured (saturated,
    unlike the light panel, the dark text and the grey edge)."""
    saturation = pixels.max(axis=2).astype(int) - pixels.min(axis=2).astype(int)
    columns = (saturation > 120).sum(axis=0)
    x = int(np.flatnonzero(columns == columns.max()).mean())
    return x, np.flatnonzero(saturation[:, x] > 35)


@needs_pillow
def test_the_bar_shows_the_colour_map_from_high_at_the_top_to_low_at_the_bottom(tmp_path: Path) -> None:
    path = png(tmp_path, (640, 360))
    assert composite_legend(path, [LegendEntry("/points", HEIGHT)])
    pixels = np.asarray(open_png(path).convert("RGB"))
    x, rows = bar_column(pixels)
    assert x > 640 * 0.75  # in the right-hand corner
    top, bottom = rows.min(), rows.max()
    assert rows.max() < 360 * 0.6 and bottom - top + 1 == LegendLayout.for_height(360).bar_height_px
    expected = np.round(color_map_srgb("turbo", np.linspace(1.0, 0.0, bottom - top + 1)) * 255)
    np.testing.assert_allclose(pixels[top:bottom + 1, x].astype(float), expected, atol=2)
    # the panel: light, with dark text (labels and title) around the bar, the picture elsewhere untouched
    dark = (pixels.max(axis=2) < 90)
    assert dark[:, x + 4:].sum() > 100 and dark[:top, x - 20:].sum() > 30
    np.testing.assert_array_equal(pixels[:, :400], np.broadcast_to(BACKGROUND, (360, 400, 3)))
    np.testing.assert_array_equal(pixels[250:], np.broadcast_to(BACKGROUND, (110, 640, 3)))


@needs_pillow
def test_the_legend_grows_with_the_picture_and_keeps_its_mode(tmp_path: Path) -> None:
    sizes = {}
    for width, height in ((640, 360), (1920, 1080)):
        path = png(tmp_path, (width, height), "RGBA", f"{width}.png")
        composite_legend(path, [LegendEntry("/points", HEIGHT)])
        image = open_png(path)
        assert image.mode == "RGBA" and image.size == (width, height)
        pixels = np.asarray(image.convert("RGB"))
        _, rows = bar_column(pixels)
        dark_rows = np.flatnonzero((pixels.max(axis=2) < 90).any(axis=1))
        sizes[height] = (rows.size, dark_rows.max() - dark_rows.min())
    assert sizes[1080][0] == pytest.approx(3 * sizes[360][0], rel=0.02)  # bar height
    assert sizes[1080][1] == pytest.approx(3 * sizes[360][1], rel=0.1)  # the text's extent
    assert LegendLayout.for_height(180).font_px == 10  # never below 10 px


@needs_pillow
def test_two_scales_give_two_bars_side_by_side(tmp_path: Path) -> None:
    path = png(tmp_path, (800, 450))
    intensity = ColorScale("intensity", "", 100.0, 3000.0, "viridis")
    composite_legend(path, [LegendEntry("/points", HEIGHT), LegendEntry("/scan", intensity)])
    pixels = np.asarray(open_png(path).convert("RGB"))
    saturation = pixels.max(axis=2).astype(int) - pixels.min(axis=2).astype(int)
    middle_row = np.flatnonzero(saturation.max(axis=1) > 120)
    columns = np.flatnonzero(saturation[int(np.median(middle_row))] > 60)
    assert np.ptp(columns) > 40  # two bars apart
    low_viridis = np.round(color_map_srgb("viridis", [0.0])[0] * 255)
    assert np.any(np.all(np.abs(pixels.reshape(-1, 3).astype(float) - low_viridis) <= 2, axis=1))


@needs_pillow
def test_nothing_to_draw_leaves_the_file_alone(tmp_path: Path) -> None:
    path = png(tmp_path, (64, 36))
    before = path.read_bytes()
    assert composite_legend(path, []) is False and path.read_bytes() == before


def test_legend_entries_come_from_colour_mapped_tracks_only() -> None:
    class Geometry:
        def __init__(self, scales: tuple[ColorScale, ...]) -> None:
            self.color_scales = scales

    tracks = [DisplayTrack("/rgb_cloud", "t", "points", Geometry(()), DisplayCounts()),
              DisplayTrack("/scan", "t", "points", Geometry((HEIGHT,)), DisplayCounts()),
              DisplayTrack("/plan", "t", "lines", object(), DisplayCounts())]
    assert legend_entries(tracks) == [LegendEntry("/scan", HEIGHT)]
    assert LegendEntry("/scan", HEIGHT).title(False) == "height, m"
    assert LegendEntry("/i", ColorScale("intensity", "", 0, 1, "gray")).title(True) == "/i intensity"


def test_labels_have_the_decimals_their_span_needs() -> None:
    assert [format_value(v, 3.0) for v in (2.5, 1.0, -0.5)] == ["2.5", "1.0", "-0.5"]
    assert format_value(3400.0, 3300.0) == "3400" and format_value(0.0123, 0.02) == "0.012"
    assert format_value(-0.0001, 1.0) == "0.00" and format_value(0.0, 10.0) == "0.0"


@needs_pillow
def test_a_value_the_same_everywhere_gets_one_swatch_and_one_label(tmp_path: Path) -> None:
    path = png(tmp_path, (640, 360))
    composite_legend(path, [LegendEntry("/scan", ColorScale("range", "m", 2.0, 2.0, "turbo"))])
    pixels = np.asarray(open_png(path).convert("RGB"))
    x, rows = bar_column(pixels)
    layout = LegendLayout.for_height(360)
    assert rows.size == layout.bar_width_px  # a square, not a bar
    middle = np.round(color_map_srgb("turbo", [0.5])[0] * 255)
    np.testing.assert_allclose(pixels[rows, x].astype(float), np.tile(middle, (rows.size, 1)), atol=2)
    panel = np.flatnonzero((pixels[:, x] != BACKGROUND).any(axis=1))
    assert panel.max() < 4 * layout.font_px + 2 * layout.margin_px  # the panel shrinks to the swatch
