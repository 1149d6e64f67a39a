"""The figure's page (pure): where each panel, its label line and the legend's colour bars go, in whole pixels.

The page is exactly ``round(width_in * dpi)`` pixels wide, the width of a paper column (3.5 in) or page (7 in).
Panels sit in a grid of ``columns`` (one row by default), all the same size, with one margin on the left and right
and one gutter between neighbours, so that, in whole pixels::

    width_px == columns * panel_width + 2 * margin + (columns - 1) * gutter

The margin and the gutter are both about 0.6 of the text height (the margin takes the pixels a whole-pixel panel
width leaves over, a few at most). The same gutter separates rows, and the legend from the grid. The margin above the
grid and below everything equals the side margins.

Text is sized for print: 8 pt at the page's resolution (33 px at 300 dpi), the smallest size journals accept for
figure text. Under each panel, when the page is labelled, go ``label_lines`` lines of text (its label, ``t = 2.0
s``, and its caption); below the grid a legend strip of ``legend_rows`` rows, one horizontal colour bar each, with
its title on the left and its values under it (:func:`legend_row_parts` gives a row's parts).

:func:`parse_width` reads a width as the ``--width`` option writes it (``3.5in``, ``89mm``...).
"""

from __future__ import annotations

import math
import re

from apollo_blender_core.errors import FigureError, OptionError
from apollo_blender_core.planning.figure.model import PageLayout

PRINT_FONT_PT = 8.0
"""The text height on paper, in points (1/72 in)."""
MIN_FONT_PX = 8
"""The text height never drops under this many pixels, however low the resolution."""
GAP_FRACTION = 0.6
"""Margins and gutters as a share of the text height."""
LINE_FRACTION = 1.25
"""A line of text as a share of the text height."""
MIN_PANEL_FONTS = 3
"""A panel is at least this many text heights wide (narrower, its label cannot be read under it)."""
MAX_WIDTH_IN = 48.0
"""No page is wider (an A0 poster's long side is 46.8 in); a larger number is usually a width missing its unit."""
MAX_PAGE_PX = 30_000
"""No page is wider in pixels (width times dpi)."""

_INCHES_PER_UNIT = {"": 1.0, "in": 1.0, "inch": 1.0, "inches": 1.0, '"': 1.0, "mm": 1 / 25.4, "cm": 1 / 2.54,
                    "pt": 1 / 72}
_WIDTH = re.compile(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(in|inch|inches|\"|mm|cm|pt)?\s*", re.IGNORECASE)


def parse_width(text: str) -> float:
    """A page width in inches from ``"3.5in"``, ``"7in"``, ``"89mm"``, ``"8.9cm"``, ``"252pt"`` or a bare number
    (inches): the one reading of ``--width``.

    Raises:
        OptionError: text that is not a positive length in one of these units, or wider than any page.
    """
    match = _WIDTH.fullmatch(text)
    if match is None:
        raise OptionError(f"the width must be a length such as 3.5in, 7in, 89mm or 8.9cm (a bare number is "
                          f"inches); got {text!r}")
    inches = float(match.group(1)) * _INCHES_PER_UNIT[(match.group(2) or "").lower()]
    check_width(inches, text)
    return inches


def check_width(width_in: float, text: str | None = None) -> None:
    """Raise :class:`OptionError` unless ``width_in`` is a page width (positive, at most :data:`MAX_WIDTH_IN`);
    ``text`` is how the user wrote it, for the message."""
    shown = repr(text) if text is not None else f"{width_in:g} in"
    if not math.isfinite(width_in) or width_in <= 0:
        raise OptionError(f"the width must be positive, e.g. 3.5in for a paper column; got {shown}")
    if width_in > MAX_WIDTH_IN:
        raise OptionError(f"the width {shown} is {width_in:g} in, wider than any page (at most {MAX_WIDTH_IN:g} in); "
                          f"give the unit, e.g. {width_in:g}mm")


def font_px_for(dpi: int) -> int:
    """The text height in pixels of :data:`PRINT_FONT_PT` at ``dpi`` (at least :data:`MIN_FONT_PX`)."""
    return max(MIN_FONT_PX, round(PRINT_FONT_PT * dpi / 72))


def line_px_for(font_px: int) -> int:
    """The height of one line of text."""
    return round(LINE_FRACTION * font_px)


def legend_row_parts(font_px: int) -> tuple[int, int, int, int]:
    """``(bar_height, tick, text_line, row_gap)`` of one legend row, in pixels: the colour bar, the ticks under it,
    the line of values under them, and the space before the next row."""
    return max(4, round(0.7 * font_px)), max(2, round(0.3 * font_px)), line_px_for(font_px), round(0.5 * font_px)


def legend_height_px(font_px: int, rows: int) -> int:
    """The height of a legend strip of ``rows`` bars (0 for none)."""
    if rows <= 0:
        return 0
    bar, tick, line, gap = legend_row_parts(font_px)
    return rows * (bar + tick + line) + (rows - 1) * gap


def _grid_widths(width_px: int, columns: int, gap_px: int) -> tuple[int, int, int]:
    """``(panel_width, margin, gutter)`` with ``columns * panel + 2 * margin + (columns - 1) * gutter ==
    width_px``, the panel as wide as it can be with margin and gutter at least ``gap_px``."""
    for gutter in (gap_px, gap_px + 1):  # with an even number of columns only the gutter's parity can make it fit
        panel = (width_px - 2 * gap_px - (columns - 1) * gutter) // columns
        for width in (panel, panel - 1):  # with an odd number of columns one pixel less of panel makes it fit
            rest = width_px - columns * width - (columns - 1) * gutter
            if rest % 2 == 0 and rest >= 2 * gap_px:
                return width, rest // 2, gutter
    raise AssertionError("unreachable: one gutter parity and one panel width always fit")


def plan_page(num_panels: int, columns: int | None, width_in: float, dpi: int, panel_aspect: float,
              labelled: bool, legend_rows: int, *, label_lines: int = 1) -> PageLayout:
    """The page of ``num_panels`` panels of aspect ``panel_aspect`` (width / height) in ``columns`` columns.

    Args:
        num_panels: how many pictures the page holds (at least 1).
        columns: the grid's columns; None or 0: every panel in one row. More columns than panels: one row.
        width_in, dpi: the page's width in inches and its resolution; the page is ``round(width_in * dpi)`` px wide.
        panel_aspect: a panel's width over its height (16/9 for 1920x1080).
        labelled: a line of text (``label_lines`` lines) under every panel for its label and caption.
        legend_rows: colour bars in the legend strip under the grid (0: no legend).

    Returns:
        the layout; ``panel_px`` is the size the panels render at.

    Raises:
        OptionError: a bad width, resolution or column count (an option's value), or a page too narrow for its
            columns.
        FigureError: no panels, a panel aspect that is not a positive number, or a negative row count.
    """
    if num_panels < 1:
        raise FigureError(f"a figure page needs at least one panel, got {num_panels}")
    if not math.isfinite(panel_aspect) or panel_aspect <= 0:
        raise FigureError(f"a panel's aspect (width / height) must be a positive number, got {panel_aspect!r}")
    if legend_rows < 0 or label_lines < 0:
        raise FigureError(f"legend rows and label lines cannot be negative, got {legend_rows} and {label_lines}")
    if columns is not None and columns < 0:
        raise OptionError(f"--columns must be a positive number of columns, got {columns}")
    check_width(width_in)
    if dpi <= 0:
        raise OptionError(f"--dpi must be a positive resolution in dots per inch, e.g. 300; got {dpi}")
    width_px = round(width_in * dpi)
    if width_px > MAX_PAGE_PX:
        raise OptionError(f"a page {width_in:g} in wide at {dpi} dpi is {width_px} px, more than {MAX_PAGE_PX}; "
                          f"lower --dpi (300 is print quality)")
    cols = num_panels if not columns else min(columns, num_panels)
    rows = math.ceil(num_panels / cols)
    font = font_px_for(dpi)
    gap = max(2, round(GAP_FRACTION * font))
    min_panel = max(16, MIN_PANEL_FONTS * font)
    if width_px - 2 * gap - (cols - 1) * (gap + 1) < cols * (min_panel + 1):
        raise OptionError(f"a page {width_in:g} in wide at {dpi} dpi ({width_px} px) is too narrow for {cols} columns "
                          f"of panels (each needs at least {min_panel} px); use fewer --columns or a larger --width")
    panel_w, margin, gutter = _grid_widths(width_px, cols, gap)
    panel_h = max(1, round(panel_w / panel_aspect))
    line = line_px_for(font)
    lines = label_lines if labelled else 0
    label_pad = round(0.25 * font) if lines else 0
    cell_h = panel_h + label_pad + lines * line
    panel_origins = tuple((margin + (i % cols) * (panel_w + gutter), margin + (i // cols) * (cell_h + gutter))
                          for i in range(num_panels))
    label_origins = tuple((x, y + panel_h + label_pad) for x, y in panel_origins) if lines else ()
    grid_bottom = margin + rows * cell_h + (rows - 1) * gutter
    legend_box = None
    height = grid_bottom + margin
    if legend_rows:
        legend_h = legend_height_px(font, legend_rows)
        legend_box = (margin, grid_bottom + gutter, width_px - 2 * margin, legend_h)
        height = grid_bottom + gutter + legend_h + margin
    return PageLayout(size_px=(width_px, height), dpi=dpi, panel_px=(panel_w, panel_h), columns=cols, rows=rows,
                      panel_origins=panel_origins, label_origins=label_origins, legend_box=legend_box,
                      font_px=font, margin_px=margin, gutter_px=gutter, label_lines=lines, legend_rows=legend_rows)
