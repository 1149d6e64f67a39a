"""Colour bars for stills (pure): what ``replay --render OUT.png --legend`` draws onto the rendered picture.

One vertical bar per colour-mapped value of the displays (:class:`~apollo_blender_core.planning.displays.points.
ColorScale`: a point topic coloured by intensity, height or range), in the top-right corner on a light panel:
the value's name and unit above the bar (``height (m)``; with several bars, the topic first), the value at the
top, the middle and the bottom of the bar beside it (a value that is the same everywhere: one swatch of the map's
middle colour and its value). Everything is sized from the picture's height (the font is
3.2 % of it, never under 10 px), so a draft and a final render carry the same legend and it stays legible when a
figure is printed at column width.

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

from apollo_blender_core.errors import RenderError
from apollo_blender_core.model.colors import color_map_srgb
from apollo_blender_core.planning.displays.model import DisplayTrack
from apollo_blender_core.planning.displays.points import ColorScale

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
        name = f"{self.scale.field} ({self.scale.unit})" if self.scale.unit else self.scale.field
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


def format_value(value: float, span: float) -> str:
    """``value`` with as many decimals as a bar of ``span`` needs to tell its three labels apart."""
    if span <= 0 or not math.isfinite(span):
        decimals = 2
    else:
        decimals = min(4, max(0, 1 - math.floor(math.log10(span / 2))))
    text = f"{value:.{decimals}f}"
    return "0" if float(text) == 0 else text


def _font(size_px: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size_px)  # Pillow's own sans (FreeType), whatever the system has
    except (TypeError, OSError):  # a Pillow without FreeType: its fixed bitmap font
        return ImageFont.load_default()


def _text_size(draw: Any, text: str, font: Any) -> tuple[int, int]:
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    return int(right - left), int(bottom - top)


def draw_legend(image: Any, entries: Sequence[LegendEntry]) -> Any:
    """``image`` (a PIL image) with the colour bars of ``entries`` drawn in its top-right corner; a new RGBA image
    (``image`` itself when there is nothing to draw)."""
    from PIL import Image, ImageDraw

    if not entries:
        return image
    width, height = image.size
    layout = LegendLayout.for_height(height)
    font = _font(layout.font_px)
    overlay = Image.new("RGBA", image.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    with_topic = len(entries) > 1
    blocks = []
    for entry in entries:
        s = entry.scale
        if s.high > s.low:
            labels = [format_value(v, s.high - s.low) for v in (s.high, (s.low + s.high) / 2, s.low)]
        else:  # one value everywhere: one swatch of the map's middle colour, one label
            labels = [format_value(s.low, abs(s.low))]
        label_width = max(_text_size(draw, t, font)[0] for t in labels)
        title_width, _ = _text_size(draw, entry.title(with_topic), font)
        bar_and_labels = layout.bar_width_px + layout.tick_px + layout.padding_px // 2 + label_width
        blocks.append((entry, labels, max(title_width, bar_and_labels)))
    gap = 2 * layout.padding_px
    inner_width = sum(b[2] for b in blocks) + gap * (len(blocks) - 1)
    line = layout.font_px * 1.25
    tallest = max(layout.bar_width_px if len(labels) == 1 else layout.bar_height_px for _, labels, _ in blocks)
    inner_height = round(line + 0.5 * layout.font_px + tallest + 0.5 * layout.font_px)
    right = width - layout.margin_px
    left = right - inner_width - 2 * layout.padding_px
    top = layout.margin_px
    bottom = top + inner_height + 2 * layout.padding_px
    draw.rounded_rectangle((left, top, right, bottom), radius=layout.padding_px, fill=PANEL_RGBA)
    x = left + layout.padding_px
    for entry, labels, block_width in blocks:
        y = top + layout.padding_px
        draw.text((x, y), entry.title(with_topic), font=font, fill=(*TEXT_RGB, 255))
        bar_top = round(y + line + 0.5 * layout.font_px)
        constant = len(labels) == 1
        bar_height = layout.bar_width_px if constant else layout.bar_height_px
        bar_bottom = bar_top + bar_height
        rows = np.full(bar_height, 0.5) if constant else np.linspace(1.0, 0.0, bar_height)  # high end at the top
        colors = np.round(color_map_srgb(entry.scale.color_map, rows) * 255).astype(np.uint8)
        bar = np.repeat(colors[:, None, :], layout.bar_width_px, axis=1)
        alpha = np.full((*bar.shape[:2], 1), 255, np.uint8)
        overlay.paste(Image.fromarray(np.concatenate([bar, alpha], axis=2), "RGBA"), (x, bar_top))
        bar_right = x + layout.bar_width_px
        draw.rectangle((x - 1, bar_top - 1, bar_right, bar_bottom), outline=EDGE_RGBA, width=1)
        middle = (bar_top + bar_bottom - 1) / 2
        ats = [middle] if constant else [bar_top, middle, bar_bottom - 1]
        for label, at in zip(labels, ats, strict=True):
            draw.line((bar_right, at, bar_right + layout.tick_px, at), fill=EDGE_RGBA,
                      width=max(1, layout.font_px // 12))
            draw.text((bar_right + layout.tick_px + layout.padding_px // 2, at), label, font=font,
                      fill=(*TEXT_RGB, 255), anchor="lm")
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
