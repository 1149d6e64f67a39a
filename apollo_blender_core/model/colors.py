"""Colours (pure): sRGB <-> linear, the colour maps, colour parsing and contrast against a background.

Conventions: a display colour (what a message, a style file or the command line gives) is sRGB in 0..1; Blender
and every plan hold linear RGB. Alpha, a 4th channel, is never converted; like the colour channels it is clipped to
0..1 (a value outside it has no meaning).

Colour maps take values in 0..1 (clipped; NaN gives the map's low end):

- ``turbo`` (the default of point displays): Google's rainbow made perceptually smooth, dark blue through cyan,
  green, yellow and orange to dark red;
- ``viridis``: matplotlib's perceptually uniform map, dark purple through blue and green to yellow;
- ``gray``: black to white;
- ``rainbow``: RViz's default ramp, piecewise linear through red (0), yellow, green, cyan, blue and magenta (1).

turbo and viridis are stored as their published values at 33 evenly spaced points (sRGB, 8 bits), interpolated
linearly in sRGB (within 3.3/255 of the 256-entry published tables).

Contrast follows WCAG 2: the relative luminance of a colour, and the ratio ``(L_light + 0.05) / (L_dark + 0.05)``
between two colours (1 for equal colours, 21 for black on white). 3 is the least WCAG asks of graphics.
"""

from __future__ import annotations

import re
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "COLOR_MAPS",
    "MIN_CONTRAST",
    "color_map_linear",
    "color_map_srgb",
    "contrast_ratio",
    "contrasting",
    "linear_to_srgb",
    "parse_color",
    "relative_luminance",
    "srgb_to_linear",
]

COLOR_MAPS = ("turbo", "viridis", "gray", "rainbow")
MIN_CONTRAST = 3.0
"""The contrast ratio a flat colour keeps against the background (WCAG 2's minimum for graphics)."""

_STOPS_HEX = {
    "turbo": "30123b 392a73 4040a2 4456c7 466be3 4680f6 4294ff 37a8fa 28bceb 1ccdd8 18ddc2 1fe9af 32f298 4ef97d "
             "6dfe62 8bff4b a4fc3c b9f635 cdec34 dfdf37 eecf3a f8be39 fdac34 fe962b fb7e21 f46617 eb500e df3f08 "
             "d02f05 be2102 a91601 920b01 7a0403",
    "viridis": "440154 470d60 48186a 482374 472d7b 453781 424086 3e4989 3b528b 375b8d 33638d 2f6b8e 2c728e 297a8e "
               "26828e 23898e 21918c 1f988b 1fa088 22a785 28ae80 32b67a 3fbc73 4ec36b 5ec962 70cf57 84d44b 98d83e "
               "addc30 c2df23 d8e219 ece51b fde725",
    "gray": "000000 ffffff",
    "rainbow": "ff0000 ffff00 00ff00 00ffff 0000ff ff00ff",
}
_TABLE_STEPS = 160 * 128 + 1  # the linear lookup tables: every stop of every map (k/32, k/5, k) is on a step
_HEX_COLOR = re.compile(r"#?([0-9a-fA-F]{3}|[0-9a-fA-F]{6})")


def srgb_to_linear(rgba: ArrayLike) -> NDArray[np.float32]:
    """sRGB colours ``(..., 3 or 4)`` in 0..1 to linear RGB; alpha (a 4th channel) is kept; all clipped to 0..1."""
    c = np.clip(np.asarray(rgba, dtype=np.float64), 0.0, 1.0)
    out = c.copy()
    rgb = c[..., :3]
    out[..., :3] = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return out.astype(np.float32)


def linear_to_srgb(rgba: ArrayLike) -> NDArray[np.float32]:
    """Inverse of :func:`srgb_to_linear` (the same clipping)."""
    c = np.clip(np.asarray(rgba, dtype=np.float64), 0.0, 1.0)
    out = c.copy()
    rgb = c[..., :3]
    out[..., :3] = np.where(rgb <= 0.0031308, rgb * 12.92, 1.055 * rgb ** (1.0 / 2.4) - 0.055)
    return out.astype(np.float32)


def _check_map(name: str) -> None:
    if name not in _STOPS_HEX:
        raise ValueError(f"unknown colour map {name!r}: use one of {', '.join(COLOR_MAPS)}")


@cache
def _stops(name: str) -> NDArray[np.float64]:
    return np.array([[int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)] for h in _STOPS_HEX[name].split()])


def color_map_srgb(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """``(n,)`` values in 0..1 (clipped; NaN: the low end) -> ``(n, 3)`` sRGB colours of the map ``name``.

    Raises:
        ValueError: ``name`` is not one of :data:`COLOR_MAPS`.
    """
    _check_map(name)
    stops = _stops(name)
    v = np.nan_to_num(np.clip(np.asarray(values, dtype=np.float64).reshape(-1), 0.0, 1.0), nan=0.0)
    at = np.linspace(0.0, 1.0, len(stops))
    return np.stack([np.interp(v, at, stops[:, c]) for c in range(3)], axis=-1)


@cache
def _linear_table(name: str) -> NDArray[np.float32]:
    return srgb_to_linear(color_map_srgb(name, np.linspace(0.0, 1.0, _TABLE_STEPS)))


def color_map_linear(name: str, values: ArrayLike) -> NDArray[np.float32]:
    """``(n,)`` values in 0..1 (clipped; NaN: the low end) -> ``(n, 3)`` linear colours of the map ``name``, read
    from a table of 20481 steps (within 3e-4 of converting :func:`color_map_srgb`, far below one 8-bit step).

    Raises:
        ValueError: ``name`` is not one of :data:`COLOR_MAPS`.
    """
    _check_map(name)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    steps = np.fmin(np.fmax(v * (_TABLE_STEPS - 1) + 0.5, 0), _TABLE_STEPS - 1).astype(np.intp)  # NaN -> 0
    table: NDArray[np.float32] = _linear_table(name)[steps]
    return table


def parse_color(value: Any) -> tuple[float, float, float]:
    """A display colour: ``"#rrggbb"``, ``"#rgb"`` (the ``#`` optional) or three numbers in 0..1 -> sRGB (r, g, b).

    Raises:
        ValueError: anything else, with what was given.
    """
    if isinstance(value, str):
        match = _HEX_COLOR.fullmatch(value.strip())
        if match is None:
            raise ValueError(f"colour {value!r}: give '#rrggbb' (e.g. '#ff8800') or [r, g, b] in 0..1")
        digits = match.group(1)
        if len(digits) == 3:
            digits = "".join(d * 2 for d in digits)
        r, g, b = (int(digits[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
        return (r, g, b)
    try:
        numbers = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ValueError(f"colour {value!r}: give '#rrggbb' (e.g. '#ff8800') or [r, g, b] in 0..1") from None
    if len(numbers) != 3 or not all(0.0 <= v <= 1.0 for v in numbers):
        raise ValueError(f"colour {value!r}: give '#rrggbb' (e.g. '#ff8800') or [r, g, b] in 0..1")
    return (numbers[0], numbers[1], numbers[2])


def relative_luminance(srgb: ArrayLike) -> float:
    """WCAG 2's relative luminance of an sRGB colour (r, g, b): 0 black .. 1 white."""
    linear = srgb_to_linear(np.asarray(srgb, dtype=np.float64)[:3])
    return float(np.dot(linear, (0.2126, 0.7152, 0.0722)))


def contrast_ratio(srgb_a: ArrayLike, srgb_b: ArrayLike) -> float:
    """WCAG 2's contrast ratio of two sRGB colours: 1 (equal) .. 21 (black and white)."""
    la, lb = sorted((relative_luminance(srgb_a), relative_luminance(srgb_b)))
    return (lb + 0.05) / (la + 0.05)


def contrasting(srgb: ArrayLike, background_srgb: ArrayLike, min_ratio: float = MIN_CONTRAST
                ) -> tuple[float, float, float]:
    """``srgb`` itself when it stands out against ``background_srgb`` by at least ``min_ratio``, else the same hue
    made darker (on a light background: linear RGB scaled down) or lighter (on a dark one: mixed towards white)
    until it does. Both are sRGB (r, g, b) in 0..1."""
    color = np.clip(np.asarray(srgb, dtype=np.float64)[:3], 0.0, 1.0)
    if contrast_ratio(color, background_srgb) >= min_ratio:
        return (float(color[0]), float(color[1]), float(color[2]))
    linear = srgb_to_linear(color).astype(np.float64)
    luminance, background = relative_luminance(color), relative_luminance(background_srgb)
    darker = (background + 0.05) / min_ratio - 0.05
    lighter = min_ratio * (background + 0.05) - 0.05
    if darker >= 0.0 and (background >= 0.5 or lighter > 1.0):
        # scaling linear RGB keeps the hue and scales the luminance; black when the colour has none
        linear = linear * (darker / luminance) if luminance > 0 else np.zeros(3)
    else:
        target = min(lighter, 1.0)
        t = (target - luminance) / (1.0 - luminance) if luminance < 1.0 else 0.0
        linear = linear + t * (1.0 - linear)
    out = linear_to_srgb(linear)
    return (float(out[0]), float(out[1]), float(out[2]))
