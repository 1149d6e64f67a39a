"""The colour module: sRGB transfer, the colour maps at their published values, colour parsing, WCAG contrast."""

from __future__ import annotations

import numpy as np
import pytest
from support.display_scenes import rviz_rainbow

from apollo_blender_core.model.colors import (
    COLOR_MAPS,
    color_map_linear,
    color_map_srgb,
    contrast_ratio,
    contrasting,
    linear_to_srgb,
    parse_color,
    relative_luminance,
    srgb_to_linear,
)

RNG = np.random.default_rng(5)


def hex_rgb(text: str) -> list[float]:
    return [int(text[i:i + 2], 16) / 255 for i in (1, 3, 5)]


# Published values of the maps (matplotlib's 256-entry tables, as hex), at points between and on our stops.
KNOWN = {
    "turbo": {0.0: "#30123b", 0.1: "#4559cb", 0.25: "#28bceb", 0.3: "#19d5cd", 0.5: "#a4fc3c", 0.6: "#e1dd37",
              0.75: "#fb7e21", 0.9: "#c32503", 1.0: "#7a0403"},
    "viridis": {0.0: "#440154", 0.1: "#482475", 0.25: "#3b528b", 0.3: "#355f8d", 0.5: "#21918c", 0.6: "#22a884",
                0.75: "#5ec962", 0.9: "#bddf26", 1.0: "#fde725"},
    "gray": {0.0: "#000000", 0.5: "#808080", 1.0: "#ffffff"},
}


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_colour_maps_give_their_published_values(name: str) -> None:
    values = list(KNOWN[name])
    got = color_map_srgb(name, values)
    expected = [hex_rgb(KNOWN[name][v]) for v in values]
    np.testing.assert_allclose(got, expected, atol=3.5 / 255)  # linear between 33 stops: within 3.3/255
    on_stops = [v for v in values if (v * 32) % 1 == 0]
    np.testing.assert_allclose(color_map_srgb(name, on_stops), [hex_rgb(KNOWN[name][v]) for v in on_stops],
                               atol=0.6 / 255 if name == "gray" else 1e-9)


def test_rainbow_is_rviz_s_intensity_ramp() -> None:
    values = np.linspace(-0.1, 1.1, 241)
    np.testing.assert_allclose(color_map_srgb("rainbow", values), [rviz_rainbow(v) for v in values], atol=1e-12)


def test_turbo_and_viridis_are_perceptually_ordered() -> None:
    """viridis' lightness rises monotonically; turbo's rises to its middle and falls after (as published)."""
    v = np.linspace(0, 1, 65)
    lum = [relative_luminance(c) for c in color_map_srgb("viridis", v)]
    assert np.all(np.diff(lum) > 0)
    turbo = [relative_luminance(c) for c in color_map_srgb("turbo", v)]
    peak = int(np.argmax(turbo))
    assert 0.35 < v[peak] < 0.65 and turbo[0] < 0.05 and turbo[-1] < 0.05


@pytest.mark.parametrize("name", COLOR_MAPS)
def test_linear_tables_match_converting_the_map(name: str) -> None:
    values = np.concatenate([RNG.uniform(-0.1, 1.1, 50_000), np.arange(33) / 32, np.arange(6) / 5])
    exact = srgb_to_linear(color_map_srgb(name, values))
    error = np.abs(color_map_linear(name, values) - exact)
    assert error.max() <= 3e-4 and error[-39:].max() < 1e-6  # stops exactly
    np.testing.assert_array_equal(color_map_linear(name, [np.nan]), color_map_linear(name, [0.0]))


def test_unknown_colour_map_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown colour map 'jet': use one of turbo, viridis, gray, rainbow"):
        color_map_srgb("jet", [0.5])


def test_srgb_round_trip_and_clipping() -> None:
    c = RNG.uniform(0, 1, (100, 4))
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(c)), c, atol=1e-5)
    assert srgb_to_linear([0.5, 0.5, 0.5])[0] == pytest.approx(0.214, abs=1e-3)
    np.testing.assert_allclose(srgb_to_linear([1.5, -0.2, 0.0, 1.7]), [1.0, 0.0, 0.0, 1.0])  # alpha clipped too
    np.testing.assert_allclose(srgb_to_linear([0.2, 0.2, 0.2, 0.4])[3], 0.4)  # alpha not converted


def test_parse_color() -> None:
    assert parse_color("#ff8800") == pytest.approx((1.0, 136 / 255, 0.0))
    assert parse_color("F80") == pytest.approx((1.0, 136 / 255, 0.0))
    assert parse_color([0.1, 0.2, 0.3]) == pytest.approx((0.1, 0.2, 0.3))
    for bad in ("#ff88", "orange", [1, 2, 3], [0.5, 0.5], 7):
        with pytest.raises(ValueError, match="give '#rrggbb'"):
            parse_color(bad)


def test_contrast_ratio_is_wcag_s() -> None:
    assert contrast_ratio((0, 0, 0), (1, 1, 1)) == pytest.approx(21.0)
    assert contrast_ratio((1, 1, 1), (1, 1, 1)) == pytest.approx(1.0)
    assert contrast_ratio(hex_rgb("#767676"), (1, 1, 1)) == pytest.approx(4.54, abs=0.01)  # WCAG's 4.5 grey


def test_contrasting_keeps_readable_colours_and_fixes_the_rest() -> None:
    white, black = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    red = (1.0, 25 / 255, 0.0)  # RViz's pose red reads on white already
    assert contrasting(red, white) == pytest.approx(red)
    green = (25 / 255, 1.0, 0.0)  # RViz's path green does not
    assert contrast_ratio(green, white) < 1.5
    darker = contrasting(green, white)
    assert contrast_ratio(darker, white) == pytest.approx(3.0, abs=0.01)
    lin, lin_darker = srgb_to_linear(green), srgb_to_linear(darker)
    np.testing.assert_allclose(lin_darker / lin_darker.max(), lin / lin.max(), atol=1e-3)  # the same hue
    assert contrast_ratio(contrasting(white, white), white) == pytest.approx(3.0, abs=0.01)  # white on white: grey
    navy = (0.0, 0.0, 0.3)
    lighter = contrasting(navy, black)
    assert contrast_ratio(lighter, black) == pytest.approx(3.0, abs=0.01) and lighter[2] > lighter[0]
    grey = (0.5, 0.5, 0.5)  # a mid-grey background: either side may do, the ratio holds
    assert contrast_ratio(contrasting(grey, grey), grey) >= 3.0 - 1e-6
