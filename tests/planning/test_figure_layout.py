"""The figure's page layout: the width identity in whole pixels, panels inside the page and apart, label lines and
the legend strip below them, print-sized text, and the errors for bad widths, resolutions and column counts."""

from __future__ import annotations

import itertools
import re

import pytest

from apollo_blender_core.errors import FigureError, OptionError
from apollo_blender_core.planning.figure.layout import (
    MAX_WIDTH_IN,
    font_px_for,
    legend_height_px,
    parse_width,
    plan_page,
)
from apollo_blender_core.planning.figure.model import PageLayout


def boxes(layout: PageLayout) -> list[tuple[int, int, int, int]]:
    w, h = layout.panel_px
    return [(x, y, x + w, y + h) for x, y in layout.panel_origins]


def overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@pytest.mark.parametrize("width_in", [3.5, 7.0, 89 / 25.4, 3.0001, 6.9])
@pytest.mark.parametrize("dpi", [72, 150, 300, 301, 600])
@pytest.mark.parametrize("columns", [1, 2, 3, 4, 5])
def test_the_page_width_is_columns_panels_plus_margins_and_gutters(width_in: float, dpi: int, columns: int) -> None:
    layout = plan_page(7, columns, width_in, dpi, 4 / 3, True, 1)
    width, _ = layout.size_px
    assert width == round(width_in * dpi)
    assert width == columns * layout.panel_px[0] + 2 * layout.margin_px + (columns - 1) * layout.gutter_px
    assert layout.columns == columns and layout.rows == -(-7 // columns)
    # margins and gutters are alike (the margin takes a few left-over pixels at most) and never vanish
    assert layout.gutter_px >= 2 and layout.margin_px >= layout.gutter_px - 1
    assert layout.margin_px - layout.gutter_px <= columns + 1


@pytest.mark.parametrize(("num", "columns", "aspect", "labelled", "legend"),
                         [(1, None, 16 / 9, False, 0), (3, None, 4 / 3, True, 1), (5, 2, 1.0, True, 2),
                          (6, 3, 0.75, False, 3), (4, 0, 2.0, True, 0), (2, 5, 4 / 3, True, 1)])
def test_panels_lie_inside_the_page_apart_with_their_labels_and_legend_below(
        num: int, columns: int | None, aspect: float, labelled: bool, legend: int) -> None:
    layout = plan_page(num, columns, 3.5, 300, aspect, labelled, legend)
    width, height = layout.size_px
    cols = num if not columns else min(columns, num)
    assert layout.columns == cols and len(layout.panel_origins) == num
    pw, ph = layout.panel_px
    assert abs(pw / ph - aspect) < 2 / ph
    panels = boxes(layout)
    for box in panels:
        assert box[0] >= 0 and box[1] >= 0 and box[2] <= width and box[3] <= height
    for a, b in itertools.combinations(panels, 2):
        assert not overlap(a, b)
    # a row's panels share their top; columns line up
    assert sorted({y for _, y in layout.panel_origins}) == sorted({layout.panel_origins[i][1]
                                                                  for i in range(0, num, cols)})
    assert layout.panel_origins[0] == (layout.margin_px, layout.margin_px)
    if labelled:
        assert layout.label_lines == 1 and len(layout.label_origins) == num
        line = round(1.25 * layout.font_px)
        for (x, y), box in zip(layout.label_origins, panels, strict=True):
            assert x == box[0] and y >= box[3]
            assert not any(overlap((x, y, x + pw, y + line), other) for other in panels)
            assert y + line <= height
    else:
        assert layout.label_origins == () and layout.label_lines == 0
    grid_bottom = max(b[3] for b in panels) + (line if labelled else 0)
    if legend:
        assert layout.legend_box is not None
        x, y, w, h = layout.legend_box
        assert (x, w) == (layout.margin_px, width - 2 * layout.margin_px)
        assert y >= grid_bottom and h == legend_height_px(layout.font_px, legend)
        assert y + h + layout.margin_px == height  # the bottom margin is the side margins
    else:
        assert layout.legend_box is None
        assert height - layout.margin_px >= grid_bottom
    assert layout.legend_rows == legend


def test_more_label_lines_and_legend_rows_make_the_page_taller_not_wider() -> None:
    plain = plan_page(3, None, 3.5, 300, 4 / 3, False, 0)
    labelled = plan_page(3, None, 3.5, 300, 4 / 3, True, 0)
    two_lines = plan_page(3, None, 3.5, 300, 4 / 3, True, 0, label_lines=2)
    legend = plan_page(3, None, 3.5, 300, 4 / 3, True, 2)
    assert {p.size_px[0] for p in (plain, labelled, two_lines, legend)} == {1050}
    assert {p.panel_px for p in (plain, labelled, two_lines, legend)} == {plain.panel_px}
    assert plain.size_px[1] < labelled.size_px[1] < two_lines.size_px[1]
    assert two_lines.size_px[1] - labelled.size_px[1] == round(1.25 * labelled.font_px)
    assert legend.size_px[1] > labelled.size_px[1]


def test_a_grid_fills_rows_left_to_right() -> None:
    layout = plan_page(5, 2, 7, 300, 1.5, True, 0)
    assert layout.rows == 3
    xs = [x for x, _ in layout.panel_origins]
    ys = [y for _, y in layout.panel_origins]
    assert xs[0] == xs[2] == xs[4] < xs[1] == xs[3]
    assert ys[0] == ys[1] < ys[2] == ys[3] < ys[4]
    assert xs[1] - xs[0] == layout.panel_px[0] + layout.gutter_px


def test_text_is_eight_points_at_the_page_resolution() -> None:
    assert font_px_for(300) == 33 and font_px_for(72) == 8 and font_px_for(600) == 67
    assert font_px_for(20) == 8  # never under 8 px
    assert plan_page(1, None, 3.5, 300, 1, True, 1).font_px == 33


@pytest.mark.parametrize(("text", "inches"), [("3.5in", 3.5), ("7in", 7.0), ("7", 7.0), ("89mm", 89 / 25.4),
                                              ("8.9cm", 8.9 / 2.54), (" 3.5 IN ", 3.5), ("252pt", 3.5),
                                              ('3.5"', 3.5), (".5in", 0.5), ("3.5inches", 3.5)])
def test_widths_read_in_inches_millimetres_centimetres_and_points(text: str, inches: float) -> None:
    assert parse_width(text) == pytest.approx(inches)


@pytest.mark.parametrize(("text", "message"), [("", "a length such as 3.5in"), ("wide", "got 'wide'"),
                                               ("3.5 ft", "got '3.5 ft'"), ("-3in", "a length such as"),
                                               ("0mm", "must be positive"), ("89", "give the unit, e.g. 89mm"),
                                               ("3.5in7", "a length such as")])
def test_bad_widths_say_what_form_to_use(text: str, message: str) -> None:
    with pytest.raises(OptionError, match=re.escape(message)):
        parse_width(text)


def test_bad_pages_raise_clear_errors() -> None:
    with pytest.raises(OptionError, match="too narrow for 12 columns"):
        plan_page(12, None, 1.0, 100, 1, True, 0)
    with pytest.raises(OptionError, match=r"--dpi must be a positive resolution.*got 0"):
        plan_page(1, None, 3.5, 0, 1, True, 0)
    with pytest.raises(OptionError, match="--columns must be a positive number of columns, got -1"):
        plan_page(3, -1, 3.5, 300, 1, True, 0)
    with pytest.raises(OptionError, match="must be positive"):
        plan_page(3, None, 0.0, 300, 1, True, 0)
    with pytest.raises(OptionError, match="wider than any page"):
        plan_page(3, None, MAX_WIDTH_IN + 1, 300, 1, True, 0)
    with pytest.raises(OptionError, match="lower --dpi"):
        plan_page(3, None, 40, 2400, 1, True, 0)
    with pytest.raises(FigureError, match="at least one panel, got 0"):
        plan_page(0, None, 3.5, 300, 1, True, 0)
    for aspect in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(FigureError, match=r"aspect .* must be a positive number"):
            plan_page(2, None, 3.5, 300, aspect, True, 0)
    with pytest.raises(FigureError, match="cannot be negative"):
        plan_page(2, None, 3.5, 300, 1, True, -1)
