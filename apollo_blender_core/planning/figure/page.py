"""The figure's page: the rendered panels on the layout of :func:`~.layout.plan_page`, with their labels and the
legend's colour bars, written as a PNG and as a PDF of the same page.

The page is drawn once, as a list of items in pixels (:func:`draw_page`: the panels' pictures, the lines of text,
the colour bars with their ticks), and each writer puts those items down: the PNG with Pillow, the PDF with
reportlab, at ``size_px / dpi`` inches, its text and bars as vectors (the text in the PNG's own font, Aileron,
embedded) and its panels as the same pixels. The colour bars are drawn by the functions that put the colour bars
of ``replay --legend`` onto stills (:mod:`apollo_blender_core.planning.legend`).

Under each panel: its label (``t = 2.0 s``) and caption, on one line (``label, caption``) or, with two label lines,
one under the other; each line centred and, if wider than the panel, set smaller (down to 6 pt) and then cut
short with ``...``. In the legend strip, one horizontal bar a row: its title (``time, s``) on the left, the values
at its ends and middle under it. A panel picture of another size than the layout's is scaled to fit its place,
keeping its shape, and centred there; a transparent one lies on the page's white.

Drawing needs Pillow, the PDF reportlab (both in the ``figures`` extra); nothing else here does.
"""

from __future__ import annotations

import importlib.util
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import FigureError
from apollo_blender_core.model.colors import linear_to_srgb
from apollo_blender_core.planning.figure.layout import legend_row_parts, line_px_for
from apollo_blender_core.planning.figure.model import LegendBar, PageLayout, Panel
from apollo_blender_core.planning.legend import (
    EDGE_RGBA,
    TEXT_RGB,
    BarMark,
    bar_marks,
    bar_ticks,
    draw_color_bar,
    load_font,
    text_size,
)

PAGE_RGB = (255, 255, 255)
SMALLEST_TEXT = 0.75
"""A label too wide for its panel is set smaller, down to this share of the page's text (6 pt of 8)."""
MAX_BAR_FONTS = 30
"""A legend bar is at most this many text heights long (3.3 in at 8 pt), however wide the page."""
PDF_FONT = "ApolloFigureSans"
"""The name the PDF's embedded font is registered under with reportlab."""
EXTRA_HINT = "pip install 'apollo_blender[figures]'"


@dataclass(frozen=True)
class PageText:
    """A line of text: its anchor ``(x, baseline)`` in pixels, ``align`` ``left`` (x is where it starts) or
    ``centre`` (x is its middle), and its height ``size_px``."""

    x: float
    baseline: float
    text: str
    size_px: int
    align: str


@dataclass(frozen=True)
class PageBar:
    """A colour bar filling ``box (x, y, width, height)``: ``srgb (n, 3)`` its colours from the left (low) end,
    ``marks`` its ticks and values (labels centred under their tick, their top at ``mark.at``)."""

    box: tuple[int, int, int, int]
    srgb: NDArray[np.float64]
    marks: tuple[BarMark, ...]


@dataclass(frozen=True)
class PageDrawing:
    """Everything on the page, in pixels from its top-left corner: ``pictures`` (each panel's RGB picture and the
    top-left corner it goes at), ``texts``, ``bars``; ``ascent_px`` maps a text size to the height of its font's
    ascender above the baseline (where a mark's label top lies)."""

    size_px: tuple[int, int]
    dpi: int
    pictures: tuple[tuple[Any, tuple[int, int]], ...]
    texts: tuple[PageText, ...]
    bars: tuple[PageBar, ...]
    font_px: int
    line_width_px: int
    ascent_px: dict[int, int]


def check_page_libraries(pdf: bool = True) -> None:
    """Raise now, before any panel renders, if the page cannot be written: Pillow missing, or reportlab for a PDF.

    Raises:
        FigureError: naming the extra that installs them.
    """
    missing = [name for name, module in (("Pillow", "PIL"), ("reportlab", "reportlab"))
               if (pdf or module == "PIL") and importlib.util.find_spec(module) is None]
    if missing:
        what = "the figure's page and its PDF need" if pdf else "the figure's page needs"
        raise FigureError(f"{what} {' and '.join(missing)}, not installed: {EXTRA_HINT}")


def _pillow() -> Any:
    try:
        import PIL.Image
    except ImportError:
        raise FigureError(f"the figure's page is drawn with Pillow, which is not installed: {EXTRA_HINT}") from None
    return PIL.Image


def _read_panel(path: str | os.PathLike[str], size: tuple[int, int]) -> tuple[Any, tuple[int, int]]:
    """The panel at ``path`` as an RGB picture on white that fits ``size`` (scaled keeping its shape when it is
    another size), and its offset in its place."""
    image_module = _pillow()
    from PIL import UnidentifiedImageError

    try:
        with image_module.open(path) as opened:
            picture = opened.convert("RGBA")
    except (OSError, UnidentifiedImageError) as exc:
        raise FigureError(f"cannot read the panel picture {path} ({exc})") from None
    if picture.size != size:
        scale = min(size[0] / picture.size[0], size[1] / picture.size[1])
        fitted = (max(1, round(picture.size[0] * scale)), max(1, round(picture.size[1] * scale)))
        picture = picture.resize(fitted, image_module.Resampling.LANCZOS)
    page = image_module.new("RGBA", picture.size, (*PAGE_RGB, 255))
    flat = image_module.alpha_composite(page, picture).convert("RGB")
    return flat, ((size[0] - picture.size[0]) // 2, (size[1] - picture.size[1]) // 2)


def _baseline_offset(font: Any, line_px: int) -> float:
    """From the top of a line of ``line_px`` to the baseline of ``font`` centred in it."""
    ascent, descent = font.getmetrics()
    return float((line_px - (ascent + descent)) / 2 + ascent)


def _fit_text(draw: Any, text: str, width_px: int, size_px: int) -> tuple[str, int]:
    """``text`` and the size it is set at to fit ``width_px``: smaller first, then cut short with ``...``."""
    smallest = max(1, round(SMALLEST_TEXT * size_px))
    for size in range(size_px, smallest - 1, -1):
        if text_size(draw, text, load_font(size))[0] <= width_px:
            return text, size
    font = load_font(smallest)
    while text and text_size(draw, text.rstrip() + "...", font)[0] > width_px:
        text = text[:-1]
    return (text.rstrip() + "..." if text else ""), smallest


def label_lines(panel: Panel, lines: int) -> list[str]:
    """The text under ``panel`` on a page with ``lines`` label lines: label and caption on one line, or one on
    each of two; empty lines dropped from the end."""
    parts = [t for t in (panel.label, panel.caption) if t]
    if lines <= 0 or not parts:
        return []
    if lines == 1:
        return [", ".join(parts)]
    return [panel.label, panel.caption][:lines] if panel.caption else [panel.label]


def bar_srgb(bar: LegendBar) -> NDArray[np.float64]:
    """A legend bar's colours (linear RGBA) as sRGB ``(n, 3)`` in 0..1, each laid over the page's white by its
    alpha."""
    colors = np.asarray(bar.colors, dtype=np.float64)
    if colors.ndim != 2 or colors.shape[0] < 1 or colors.shape[1] not in (3, 4):
        raise FigureError(f"the legend bar {bar.title!r} needs colours of shape (n, 4), got {colors.shape}")
    rgb = np.clip(colors[:, :3], 0.0, 1.0)
    if colors.shape[1] == 4:
        alpha = np.clip(colors[:, 3:4], 0.0, 1.0)
        rgb = rgb * alpha + (1.0 - alpha)  # the page is white, 1 in linear light too
    return np.asarray(linear_to_srgb(rgb), dtype=np.float64)


def draw_page(layout: PageLayout, panel_pngs: Sequence[str | os.PathLike[str]], panels: Sequence[Panel],
              legend: Sequence[LegendBar]) -> PageDrawing:
    """The items of the page (see :class:`PageDrawing`), the panels' pictures read from ``panel_pngs``.

    Raises:
        FigureError: Pillow is missing, a panel picture cannot be read, or the pictures, panels and layout
            disagree in number (or there are more legend bars than the layout has rows for).
    """
    image_module = _pillow()
    from PIL import ImageDraw

    count = len(layout.panel_origins)
    if len(panel_pngs) != count or len(panels) != count:
        raise FigureError(f"the page has {count} panels but got {len(panel_pngs)} pictures and {len(panels)} panel "
                          "descriptions")
    if len(legend) > layout.legend_rows or (legend and layout.legend_box is None):
        raise FigureError(f"the page has room for {layout.legend_rows} legend bars, got {len(legend)}")
    font_px = layout.font_px
    measure = ImageDraw.Draw(image_module.new("RGB", (1, 1)))
    pictures = []
    for path, (x, y) in zip(panel_pngs, layout.panel_origins, strict=True):
        picture, (dx, dy) = _read_panel(path, layout.panel_px)
        pictures.append((picture, (x + dx, y + dy)))
    texts: list[PageText] = []
    ascents: dict[int, int] = {}

    def add_text(x: float, top: float, line_px: int, text: str, size: int, align: str) -> None:
        font = load_font(size)
        ascents[size] = int(font.getmetrics()[0])
        texts.append(PageText(x, top + _baseline_offset(font, line_px), text, size, align))

    line = line_px_for(font_px)
    panel_w = layout.panel_px[0]
    for panel, (x, y) in zip(panels, layout.label_origins, strict=False):
        for k, text in enumerate(label_lines(panel, layout.label_lines)):
            fitted, size = _fit_text(measure, text, panel_w, font_px)
            if fitted:
                add_text(x + panel_w / 2, y + k * line, line, fitted, size, "centre")
    bars: list[PageBar] = []
    if legend and layout.legend_box is not None:
        bars = _legend_bars(layout, legend, measure, add_text)
    font = load_font(font_px)
    ascents[font_px] = int(font.getmetrics()[0])
    return PageDrawing(size_px=layout.size_px, dpi=layout.dpi, pictures=tuple(pictures), texts=tuple(texts),
                       bars=tuple(bars), font_px=font_px, line_width_px=max(1, font_px // 12), ascent_px=ascents)


def _legend_bars(layout: PageLayout, legend: Sequence[LegendBar], measure: Any, add_text: Any) -> list[PageBar]:
    """Lay out the legend rows: titles in a column on the left, the bars beside them, values under the bars."""
    assert layout.legend_box is not None
    box_x, box_y, box_w, _ = layout.legend_box
    font_px = layout.font_px
    font = load_font(font_px)
    bar_h, tick, line, gap = legend_row_parts(font_px)
    ticks = [bar_ticks(bar.low, bar.high) for bar in legend]
    title_w = max(text_size(measure, bar.title, font)[0] for bar in legend)
    half_low = max(text_size(measure, t[-1][1], font)[0] for t in ticks) / 2
    half_high = max(text_size(measure, t[0][1], font)[0] for t in ticks) / 2
    bar_x = box_x + title_w + round(max(font_px, half_low + font_px / 2))
    bar_w = min(box_w - (bar_x - box_x) - round(half_high) - 1, MAX_BAR_FONTS * font_px)
    if bar_w < 4 * font_px:
        raise FigureError(f"the legend's titles leave no room for its colour bars on a page {layout.size_px[0]} px "
                          "wide: use a wider --width or --no-legend")
    bars = []
    for row, (bar, row_ticks) in enumerate(zip(legend, ticks, strict=True)):
        top = box_y + row * (bar_h + tick + line + gap)
        add_text(box_x, top + bar_h / 2 - line / 2, line, bar.title, font_px, "left")
        width = bar_h if len(row_ticks) == 1 else bar_w  # one value everywhere: one swatch
        srgb = bar_srgb(bar)
        if len(row_ticks) == 1:
            srgb = srgb[len(srgb) // 2: len(srgb) // 2 + 1]
        bar_box = (bar_x, top, width, bar_h)
        marks = bar_marks(bar_box, row_ticks, vertical=False, tick_px=tick, text_gap_px=0)
        bars.append(PageBar(bar_box, srgb, tuple(marks)))
    return bars


def write_png(drawing: PageDrawing, path: str | os.PathLike[str]) -> None:
    """The page as a PNG (RGB, its resolution recorded in the file)."""
    image_module = _pillow()
    from PIL import ImageDraw

    page = image_module.new("RGB", drawing.size_px, PAGE_RGB)
    for picture, corner in drawing.pictures:
        page.paste(picture, corner)
    draw = ImageDraw.Draw(page)
    for text in drawing.texts:
        draw.text((text.x, text.baseline), text.text, font=load_font(text.size_px), fill=TEXT_RGB,
                  anchor="ms" if text.align == "centre" else "ls")
    font = load_font(drawing.font_px)
    for bar in drawing.bars:
        draw_color_bar(page, bar.box, bar.srgb, bar.marks, vertical=False, font=font,
                       line_px=drawing.line_width_px)
    try:
        page.save(path, format="PNG", dpi=(drawing.dpi, drawing.dpi))
    except OSError as exc:
        raise FigureError(f"cannot write the figure {path} ({exc})") from None


def _register_pdf_font(size_px: int) -> str:
    """The embedded font's name for reportlab (the PNG's Aileron); Helvetica where Pillow has no FreeType."""
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.ttfonts import TTFont

    if PDF_FONT in pdfmetrics.getRegisteredFontNames():
        return PDF_FONT
    data = getattr(load_font(size_px), "font_bytes", None)
    if not data:
        return "Helvetica"
    pdfmetrics.registerFont(TTFont(PDF_FONT, io.BytesIO(data)))
    return PDF_FONT


def write_pdf(drawing: PageDrawing, path: str | os.PathLike[str]) -> None:
    """The page as a one-page PDF, ``size_px / dpi`` inches: the panels as their pixels, text (in the embedded
    font) and colour bars (a gradient of their colours) as vectors.

    Raises:
        FigureError: reportlab is not installed, or the file cannot be written.
    """
    try:
        from reportlab.lib.colors import Color
        from reportlab.lib.utils import ImageReader
        from reportlab.pdfgen.canvas import Canvas
    except ImportError:
        raise FigureError(f"the figure's PDF is written with reportlab, which is not installed: {EXTRA_HINT}, "
                          "or leave out the PDF") from None
    pt = 72.0 / drawing.dpi
    width_px, height_px = drawing.size_px
    top = height_px * pt

    def x_of(x: float) -> float:
        return x * pt

    def y_of(y: float) -> float:  # PDF's y grows upwards from the bottom of the page
        return top - y * pt

    font_name = _register_pdf_font(drawing.font_px)
    canvas = Canvas(os.fspath(path), pagesize=(width_px * pt, top), invariant=True, initialFontName=font_name,
                    initialFontSize=drawing.font_px * pt)
    canvas.setTitle(Path(path).stem)
    canvas.setCreator("apollo_blender")
    for picture, (x, y) in drawing.pictures:
        w, h = picture.size
        canvas.drawImage(ImageReader(picture), x_of(x), y_of(y + h), w * pt, h * pt)
    text_rgb = Color(*(c / 255 for c in TEXT_RGB))
    edge_rgb = Color(*(c / 255 for c in EDGE_RGBA[:3]))
    canvas.setFillColor(text_rgb)
    for text in drawing.texts:
        canvas.setFont(font_name, text.size_px * pt)
        if text.align == "centre":
            canvas.drawCentredString(x_of(text.x), y_of(text.baseline), text.text)
        else:
            canvas.drawString(x_of(text.x), y_of(text.baseline), text.text)
    canvas.setFont(font_name, drawing.font_px * pt)
    ascent = drawing.ascent_px[drawing.font_px]
    for bar in drawing.bars:
        x, y, w, h = bar.box
        canvas.saveState()
        clip = canvas.beginPath()
        clip.rect(x_of(x), y_of(y + h), w * pt, h * pt)
        canvas.clipPath(clip, stroke=0, fill=0)
        colors = [Color(*rgb) for rgb in bar.srgb] if len(bar.srgb) > 1 else [Color(*bar.srgb[0])] * 2
        # the PNG's pixels put the ends' colours at the first and last pixel centres
        canvas.linearGradient(x_of(x + 0.5), 0, x_of(x + w - 0.5), 0, colors,
                              positions=list(np.linspace(0.0, 1.0, len(colors))), extend=True)
        canvas.restoreState()
        canvas.setStrokeColor(edge_rgb)
        canvas.setLineWidth(pt)
        canvas.rect(x_of(x - 0.5), y_of(y + h + 0.5), (w + 1) * pt, (h + 1) * pt, stroke=1, fill=0)
        canvas.setLineWidth(drawing.line_width_px * pt)
        for mark in bar.marks:
            x0, y0, x1, y1 = mark.line
            canvas.line(x_of(x0 + 0.5), y_of(y0), x_of(x1 + 0.5), y_of(y1))
            canvas.drawCentredString(x_of(mark.at[0] + 0.5), y_of(mark.at[1] + ascent), mark.text)
    canvas.showPage()
    try:
        canvas.save()
    except OSError as exc:
        raise FigureError(f"cannot write the figure {path} ({exc})") from None


def compose_page(layout: PageLayout, panel_pngs: Sequence[str | os.PathLike[str]], panels: Sequence[Panel],
                 legend: Sequence[LegendBar], png_path: str | os.PathLike[str],
                 pdf_path: str | os.PathLike[str] | None = None) -> list[Path]:
    """Lay the rendered ``panel_pngs`` (one per panel, in order) out on ``layout`` with the labels and captions of
    ``panels`` and the colour bars of ``legend``; write the page to ``png_path`` and, given ``pdf_path``, as a PDF.

    Returns:
        the files written.

    Raises:
        FigureError: Pillow (or, for the PDF, reportlab) is missing, a panel picture cannot be read, the inputs
            disagree with the layout, or a file cannot be written.
    """
    check_page_libraries(pdf=pdf_path is not None)
    drawing = draw_page(layout, panel_pngs, panels, legend)
    write_png(drawing, png_path)
    written = [Path(png_path)]
    if pdf_path is not None:
        write_pdf(drawing, pdf_path)
        written.append(Path(pdf_path))
    return written
