"""Colour bars for stills (pure): what ``replay --render OUT.png --legend`` draws onto the rendered picture.

One vertical bar per colour-mapped value of the displays (:class:`~apollo_blender_core.planning.displays.points.
ColorScale`: a point topic coloured by intensity, height or range), in the top-right corner on a light panel:
the value's name and unit above the bar (``height, m``, as a figure writes ``time, s``; with several bars, the
topic first), the value at the top, the middle and the bottom of the bar beside it (a value that is the same
everywhere: one swatch of the map's middle colour and its value). Everything is sized from the picture's height
(the font is 3.2 % of it, never under 10 px), so a draft and a final render carry the same legend and it stays
legible when a figure is printed at column width.

Drawing needs Pillow (``pip install pillow``; the ``figures`` extra); nothing else here does.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import RenderError
from apollo_blender_core.model.colors import color_map_linear, color_map_srgb
from apollo_blender_core.planning.displays.model import DisplayTrack
from apollo_blender_core.planning.displays.points import ColorScale
from apollo_blender_core.planning.figure.model import LegendBar

FONT_FRACTION = 0.032
"""Font size as a share of the picture's height."""
MIN_FONT_PX = 10
TEXT_RGB = (34, 34, 34)
PANEL_RGBA = (255, 255, 255, 215)
EDGE_RGBA = (120, 120, 120, 255)


@dataclass(frozen=True)
class LegendEntry:
    """One colour bar: the scale and the topic it belongs to."""

    topic: str
    scale: ColorScale

    def title(self, with_topic: bool) -> str:
        name = f"{self.scale.field}, {self.scale.unit}" if self.scale.unit else self.scale.field
        return f"{self.topic} {name}" if with_topic else name


@dataclass(frozen=True)
class LegendLayout:
    """Sizes in pixels for a picture of a given height."""

    font_px: int
    margin_px: int
    padding_px: int
    bar_width_px: int
    bar_height_px: int
    tick_px: int

    @classmethod
    def for_height(cls, height_px: int) -> LegendLayout:
        font = max(MIN_FONT_PX, round(FONT_FRACTION * height_px))
        return cls(font_px=font, margin_px=max(4, round(0.6 * font)), padding_px=max(3, round(0.5 * font)),
                   bar_width_px=max(6, round(0.9 * font)), bar_height_px=max(4 * font, round(0.3 * height_px)),
                   tick_px=max(2, round(0.3 * font)))


def legend_entries(tracks: Sequence[DisplayTrack]) -> list[LegendEntry]:
    """Every colour scale of the displays, in track order (a topic without one, rgb or flat, gives none)."""
    return [LegendEntry(track.topic, scale) for track in tracks
            for scale in getattr(track.geometry, "color_scales", ())]


def legend_bar(entry: LegendEntry, with_topic: bool = False, samples: int = 64) -> LegendBar:
    """``entry`` as a figure's colour bar: its title, the values at its ends and ``samples`` linear RGBA colours of
    its map from the low end to the high end."""
    colors = np.ones((samples, 4))
    colors[:, :3] = color_map_linear(entry.scale.color_map, np.linspace(0.0, 1.0, samples))
    return LegendBar(entry.title(with_topic), float(entry.scale.low), float(entry.scale.high), colors)


def legend_bars(tracks: Sequence[DisplayTrack], samples: int = 64) -> list[LegendBar]:
    """Every colour scale of the displays as a figure's colour bar (:func:`legend_entries`, titled with the topic
    when there are several)."""
    entries = legend_entries(tracks)
    return [legend_bar(entry, len(entries) > 1, samples) for entry in entries]


def format_value(value: float, span: float) -> str:
    """``value`` with as many decimals as a bar of ``span`` needs to tell its three labels apart."""
    if span <= 0 or not math.isfinite(span):
        decimals = 2
    else:
        decimals = min(4, max(0, 1 - math.floor(math.log10(span / 2))))
    text = f"{value:.{decimals}f}"
    return text.lstrip("-") if float(text) == 0 else text  # no "-0.0"


def load_font(size_px: int) -> Any:
    """Pillow's own sans (Aileron, FreeType) at ``size_px``, whatever fonts the system has; a Pillow without
    FreeType gives its fixed bitmap font."""
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size_px)
    except (TypeError, OSError):
        return ImageFont.load_default()


def text_size(draw: Any, text: str, font: Any) -> tuple[int, int]:
    """The width and height in pixels of ``text`` drawn in ``font``."""
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    return int(right - left), int(bottom - top)


@dataclass(frozen=True)
class BarMark:
    """A tick of a colour bar and its value: ``line (x0, y0, x1, y1)``, the label's anchor point ``at`` (left
    middle of the text beside a vertical bar, middle top under a horizontal one) and its ``text``."""

    line: tuple[float, float, float, float]
    at: tuple[float, float]
    text: str


def bar_ticks(low: float, high: float) -> list[tuple[float, str]]:
    """The labelled points of a bar from ``low`` to ``high``: ``(fraction from the low end, text)`` at its high
    end, middle and low end; a single value (``high <= low``) has one label, at the middle."""
    if high > low:
        return [(f, format_value(low + f * (high - low), high - low)) for f in (1.0, 0.5, 0.0)]
    return [(0.5, format_value(low, abs(low)))]


def bar_marks(box: tuple[int, int, int, int], ticks: Sequence[tuple[float, str]], *, vertical: bool, tick_px: int,
              text_gap_px: int) -> list[BarMark]:
    """Where the ticks of a bar filling ``box (x, y, width, height)`` go: right of a vertical bar (its low end at
    the bottom), under a horizontal one (its low end on the left), each at its pixel's centre line."""
    x, y, width, height = box
    marks = []
    for fraction, text in ticks:
        if vertical:
            at = y + height - 1 - fraction * (height - 1)
            right = x + width
            marks.append(BarMark((right, at, right + tick_px, at), (right + tick_px + text_gap_px, at), text))
        else:
            at = x + fraction * (width - 1)
            bottom = y + height
            marks.append(BarMark((at, bottom, at, bottom + tick_px), (at, bottom + tick_px + text_gap_px), text))
    return marks


def bar_pixels(srgb: Any, size: tuple[int, int], *, vertical: bool) -> NDArray[np.uint8]:
    """The pixels ``(height, width, 3)`` of a colour bar of ``size (width, height)`` from ``srgb (n, 3)``, colours
    in 0..1 sampled evenly from the low end to the high end (interpolated linearly along the bar, the ends exact):
    the low end at the bottom of a vertical bar, on the left of a horizontal one."""
    colors = np.clip(np.asarray(srgb, dtype=np.float64).reshape(-1, 3), 0.0, 1.0)
    width, height = size
    length = height if vertical else width
    at = np.linspace(0.0, 1.0, length)
    knots = np.linspace(0.0, 1.0, len(colors)) if len(colors) > 1 else np.zeros(1)
    line = np.stack([np.interp(at, knots, colors[:, c]) for c in range(3)], axis=1)
    line = np.round(line * 255).astype(np.uint8)
    if vertical:
        return np.repeat(line[::-1, None, :], width, axis=1)
    return np.repeat(line[None, :, :], height, axis=0)


def draw_color_bar(image: Any, box: tuple[int, int, int, int], srgb: Any, marks: Sequence[BarMark], *,
                   vertical: bool, font: Any, line_px: int) -> None:
    """Draw onto ``image`` (a PIL image) a colour bar filling ``box (x, y, width, height)`` with
    :func:`bar_pixels` of ``srgb``, a grey edge around it and its ``marks`` (:func:`bar_marks`), lines
    ``line_px`` wide."""
    from PIL import Image, ImageDraw

    x, y, width, height = box
    image.paste(Image.fromarray(bar_pixels(srgb, (width, height), vertical=vertical), "RGB"), (x, y))
    draw = ImageDraw.Draw(image)
    draw.rectangle((x - 1, y - 1, x + width, y + height), outline=EDGE_RGBA, width=1)
    for mark in marks:
        draw.line(mark.line, fill=EDGE_RGBA, width=line_px)
        draw.text(mark.at, mark.text, font=font, fill=(*TEXT_RGB, 255), anchor="lm" if vertical else "mt")


def draw_legend(image: Any, entries: Sequence[LegendEntry]) -> Any:
    """``image`` (a PIL image) with the colour bars of ``entries`` drawn in its top-right corner; a new RGBA image
    (``image`` itself when there is nothing to draw)."""
    from PIL import Image, ImageDraw

    if not entries:
        return image
    width, height = image.size
    layout = LegendLayout.for_height(height)
    font = load_font(layout.font_px)
    overlay = Image.new("RGBA", image.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    with_topic = len(entries) > 1
    blocks = []
    for entry in entries:
        s = entry.scale
        ticks = bar_ticks(s.low, s.high)
        label_width = max(text_size(draw, t, font)[0] for _, t in ticks)
        title_width, _ = text_size(draw, entry.title(with_topic), font)
        bar_and_labels = layout.bar_width_px + layout.tick_px + layout.padding_px // 2 + label_width
        blocks.append((entry, ticks, max(title_width, bar_and_labels)))
    gap = 2 * layout.padding_px
    inner_width = sum(b[2] for b in blocks) + gap * (len(blocks) - 1)
    line = layout.font_px * 1.25
    tallest = max(layout.bar_width_px if len(ticks) == 1 else layout.bar_height_px for _, ticks, _ in blocks)
    inner_height = round(line + 0.5 * layout.font_px + tallest + 0.5 * layout.font_px)
    right = width - layout.margin_px
    left = right - inner_width - 2 * layout.padding_px
    top = layout.margin_px
    bottom = top + inner_height + 2 * layout.padding_px
    draw.rounded_rectangle((left, top, right, bottom), radius=layout.padding_px, fill=PANEL_RGBA)
    x = left + layout.padding_px
    for entry, ticks, block_width in blocks:
        y = top + layout.padding_px
        draw.text((x, y), entry.title(with_topic), font=font, fill=(*TEXT_RGB, 255))
        bar_top = round(y + line + 0.5 * layout.font_px)
        constant = len(ticks) == 1  # one value everywhere: one swatch of the map's middle colour
        bar_height = layout.bar_width_px if constant else layout.bar_height_px
        samples = np.full(1, 0.5) if constant else np.linspace(0.0, 1.0, bar_height)
        box = (x, bar_top, layout.bar_width_px, bar_height)
        marks = bar_marks(box, ticks, vertical=True, tick_px=layout.tick_px, text_gap_px=layout.padding_px // 2)
        draw_color_bar(overlay, box, color_map_srgb(entry.scale.color_map, samples), marks, vertical=True,
                       font=font, line_px=max(1, layout.font_px // 12))
        x += block_width + gap
    return Image.alpha_composite(image.convert("RGBA"), overlay)


def composite_legend(path: str | os.PathLike[str], entries: Sequence[LegendEntry]) -> bool:
    """Draw the colour bars of ``entries`` onto the PNG at ``path`` (rewritten in place, in its own mode: RGB or
    RGBA); False when there is nothing to draw.

    Raises:
        RenderError: Pillow is not installed, or the file is not a picture it can read.
    """
    if not entries:
        return False
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:
        raise RenderError("--legend needs Pillow to draw on the picture: pip install pillow") from None
    file = Path(path)
    try:
        with Image.open(file) as opened:
            image = opened.copy()
    except (OSError, UnidentifiedImageError) as exc:
        raise RenderError(f"--legend: cannot read the rendered picture {file} ({exc})") from None
    mode = image.mode if image.mode in ("RGB", "RGBA") else "RGB"
    drawn = draw_legend(image.convert("RGBA"), entries)
    drawn.convert(mode).save(file)
    return True
