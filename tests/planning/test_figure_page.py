"""The figure's page: panel pixels pasted where the layout puts them, the labels and legend drawn (and, in the PDF,
written as text and vector shading in an embedded font), the PDF sized width x 72 points, and clear errors for
mismatched or unreadable input, or a missing Pillow."""

from __future__ import annotations

import base64
import importlib.util
import re
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apollo_blender_core.errors import FigureError
from apollo_blender_core.model.colors import linear_to_srgb, srgb_to_linear
from apollo_blender_core.planning.figure.layout import plan_page
from apollo_blender_core.planning.figure.model import LegendBar, PageLayout, Panel
from apollo_blender_core.planning.figure.page import (
    bar_srgb,
    check_page_libraries,
    compose_page,
    draw_page,
    label_lines,
)

HAVE_PILLOW = importlib.util.find_spec("PIL") is not None
needs_pillow = pytest.mark.skipif(not HAVE_PILLOW, reason="the page is drawn with Pillow (the figures extra)")
needs_reportlab = pytest.mark.skipif(importlib.util.find_spec("reportlab") is None,
                                     reason="the PDF is written with reportlab (the figures extra)")

COLORS = [(200, 40, 40), (40, 160, 60), (40, 70, 210), (230, 180, 30)]
EARLY = srgb_to_linear([0.12, 0.47, 0.71, 1.0])
LATE = srgb_to_linear([1.0, 0.5, 0.05, 1.0])
TIME_BAR = LegendBar("time, s", 0.0, 4.0, np.array([EARLY + (LATE - EARLY) * t for t in np.linspace(0, 1, 8)]))


def panels_of(n: int) -> list[Panel]:
    return [Panel(i, 2.0 * i, "figure", f"t = {2.0 * i:.1f} s", f"cap{i}") for i in range(n)]


def solid_pngs(tmp_path: Path, layout: PageLayout, size: tuple[int, int] | None = None) -> list[Path]:
    from PIL import Image

    paths = []
    for i in range(len(layout.panel_origins)):
        path = tmp_path / f"panel{i}.png"
        Image.new("RGB", size or layout.panel_px, COLORS[i % len(COLORS)]).save(path)
        paths.append(path)
    return paths


def pixels(path: Path) -> Any:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB")).astype(int)


def pdf_streams(data: bytes) -> list[bytes]:
    """Every stream of a PDF that reportlab wrote, decoded (ASCII85 and Flate)."""
    out = []
    for match in re.finditer(rb"(?<!end)stream\r?\n(.*?)\r?\n?endstream", data, re.S):
        raw = match.group(1)
        for ascii85 in (False, True):
            try:
                out.append(zlib.decompress(base64.a85decode(raw.rstrip().removesuffix(b"~>")) if ascii85 else raw))
                break
            except (zlib.error, ValueError):
                continue
        else:
            out.append(raw)
    return out


@needs_pillow
@pytest.mark.parametrize(("num", "columns"), [(3, None), (4, 2), (1, None)])
def test_each_panel_lands_where_the_layout_puts_it(tmp_path: Path, num: int, columns: int | None) -> None:
    layout = plan_page(num, columns, 3.5, 300, 4 / 3, True, 1)
    out = tmp_path / "fig.png"
    assert compose_page(layout, solid_pngs(tmp_path, layout), panels_of(num), [TIME_BAR], out) == [out]
    page = pixels(out)
    assert page.shape == (layout.size_px[1], layout.size_px[0], 3)
    w, h = layout.panel_px
    for i, (x, y) in enumerate(layout.panel_origins):
        np.testing.assert_array_equal(page[y:y + h, x:x + w], np.broadcast_to(COLORS[i], (h, w, 3)))
        # white all round it: the margin or gutter to its left and above, the label line's pad below
        assert (page[y - 1, x:x + w] == 255).all() and (page[y:y + h, x - 1] == 255).all()
        assert (page[y + h, x:x + w] == 255).all() and (page[y:y + h, x + w] == 255).all()
    from PIL import Image

    with Image.open(out) as image:
        assert image.info["dpi"] == pytest.approx((300, 300), abs=0.01)


@needs_pillow
def test_labels_are_drawn_centred_under_their_panels(tmp_path: Path) -> None:
    layout = plan_page(3, None, 3.5, 300, 4 / 3, True, 0)
    out = tmp_path / "fig.png"
    compose_page(layout, solid_pngs(tmp_path, layout), panels_of(3), [], out)
    page = pixels(out)
    line = round(1.25 * layout.font_px)
    w = layout.panel_px[0]
    for x, y in layout.label_origins:
        dark = np.argwhere(page[y:y + line, x:x + w].max(axis=2) < 100)
        assert len(dark) > 100  # text
        left, right = dark[:, 1].min(), dark[:, 1].max()
        assert abs((left + right) / 2 - w / 2) < 0.05 * w  # centred
        # cap height of 8 pt text: about 0.7 of the text height
        assert 0.55 * layout.font_px < dark[:, 0].max() - dark[:, 0].min() < 1.1 * layout.font_px
    # nothing below the labels but the bottom margin
    assert (page[layout.label_origins[0][1] + line:] == 255).all()


@needs_pillow
def test_the_legend_bar_runs_from_the_low_colour_to_the_high_colour_with_its_title_and_values(tmp_path: Path) -> None:
    layout = plan_page(2, None, 3.5, 300, 4 / 3, True, 1)
    out = tmp_path / "fig.png"
    drawing = draw_page(layout, solid_pngs(tmp_path, layout), panels_of(2), [TIME_BAR])
    compose_page(layout, solid_pngs(tmp_path, layout), panels_of(2), [TIME_BAR], out)
    page = pixels(out)
    (bar,) = drawing.bars
    x, y, w, h = bar.box
    legend_x, legend_y, legend_w, legend_h = layout.legend_box or (0, 0, 0, 0)
    assert legend_x < x and x + w <= legend_x + legend_w and legend_y <= y and y + h <= legend_y + legend_h
    row = page[y + h // 2, x:x + w]
    low, high = (np.round(linear_to_srgb(c[:3]) * 255) for c in (EARLY, LATE))
    np.testing.assert_allclose(row[0], low, atol=1)
    np.testing.assert_allclose(row[-1], high, atol=1)
    assert np.all(np.abs(np.diff(row[:, 0])) <= 3)  # a smooth ramp, red rising
    assert row[-1, 0] - row[0, 0] > 150
    # the values under the bar, the title to its left
    assert [m.text for m in bar.marks] == ["4.0", "2.0", "0.0"]
    assert "time, s" in [t.text for t in drawing.texts]
    under = page[y + h + 2:legend_y + legend_h, x - 20:x + w + 20].max(axis=2) < 100
    assert under.sum() > 100
    title = page[y - 5:y + h + 5, legend_x:x - 10].max(axis=2) < 100
    assert title.sum() > 50


def test_legend_colours_are_linear_rgba_laid_over_white() -> None:
    bar = LegendBar("t", 0, 1, np.array([[0.2, 0.5, 1.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.5]]))
    np.testing.assert_allclose(bar_srgb(bar), [linear_to_srgb([0.2, 0.5, 1.0]), [1, 1, 1],
                                               linear_to_srgb([0.5, 0.5, 0.5])], atol=1e-6)
    with pytest.raises(FigureError, match=r"legend bar 't' needs colours of shape \(n, 4\), got \(4,\)"):
        bar_srgb(LegendBar("t", 0, 1, np.ones(4)))


def test_label_and_caption_share_a_line_or_take_one_each() -> None:
    panel = Panel(0, 1.0, "figure", "t = 1.0 s", "reach")
    assert label_lines(panel, 1) == ["t = 1.0 s, reach"]
    assert label_lines(panel, 2) == ["t = 1.0 s", "reach"]
    assert label_lines(Panel(0, 1.0, "figure", "iso"), 2) == ["iso"]
    assert label_lines(Panel(0, 1.0, "figure"), 1) == [] and label_lines(panel, 0) == []


@needs_pillow
def test_a_label_too_wide_for_its_panel_is_set_smaller_then_cut_short(tmp_path: Path) -> None:
    layout = plan_page(3, None, 3.5, 300, 4 / 3, True, 0)
    long = [Panel(0, 0.0, "figure", "t = 0.0 s", "a caption far too long for the narrow panel it sits under"),
            Panel(1, 1.0, "figure", "t = 1.0 s", "somewhat longer"), Panel(2, 2.0, "figure", "t = 2.0 s")]
    drawing = draw_page(layout, solid_pngs(tmp_path, layout), long, [])
    first, second, third = drawing.texts
    assert first.text.endswith("...") and first.text.startswith("t = 0.0 s, a caption")
    assert first.size_px == round(0.75 * layout.font_px)
    assert second.text == "t = 1.0 s, somewhat longer" and second.size_px < layout.font_px
    assert third.text == "t = 2.0 s" and third.size_px == layout.font_px


@needs_pillow
def test_a_panel_of_another_size_is_fitted_and_centred(tmp_path: Path) -> None:
    layout = plan_page(1, None, 3.5, 300, 2.0, False, 0)
    w, h = layout.panel_px
    out = tmp_path / "fig.png"
    compose_page(layout, solid_pngs(tmp_path, layout, size=(100, 100)), panels_of(1), [], out)
    page = pixels(out)
    x, y = layout.panel_origins[0]
    coloured = np.argwhere((page[y:y + h, x:x + w] != 255).any(axis=2))
    assert coloured[:, 0].min() == 0 and coloured[:, 0].max() == h - 1  # the full height
    assert abs(coloured[:, 1].min() - (w - h) / 2) <= 1 and coloured[:, 1].max() - coloured[:, 1].min() + 1 == h


@needs_pillow
@needs_reportlab
@pytest.mark.parametrize("width_in", [3.5, 7.0])
def test_the_pdf_is_the_page_in_points_with_text_and_vector_bars(tmp_path: Path, width_in: float) -> None:
    layout = plan_page(3, None, width_in, 300, 4 / 3, True, 2)
    scan = LegendBar("/scan height, m", -0.5, 2.5, np.array([[0.0, 0.0, 0.5, 1.0], [0.9, 0.1, 0.0, 1.0]]))
    png, pdf = tmp_path / "fig.png", tmp_path / "fig.pdf"
    assert compose_page(layout, solid_pngs(tmp_path, layout), panels_of(3), [TIME_BAR, scan], png, pdf) == [png, pdf]
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF-") and data.count(b"/Type /Page\n") + data.count(b"/Type /Page ") >= 1
    media = re.search(rb"/MediaBox \[\s*0 0 ([0-9.]+) ([0-9.]+)\s*\]", data)
    assert media is not None
    assert float(media.group(1)) == pytest.approx(width_in * 72, abs=1e-3)
    assert float(media.group(2)) == pytest.approx(layout.size_px[1] * 72 / 300, abs=1e-3)
    content = b"\n".join(pdf_streams(data))
    for text in ("t = 0.0 s, cap0", "t = 2.0 s, cap1", "t = 4.0 s, cap2", "time, s", "/scan height, m",
                 "4.0", "-0.5", "2.5"):
        assert f"({text}) Tj".encode() in content, text
    assert content.count(b" sh") >= 2  # one gradient shading per bar: vectors, not pixels
    assert data.count(b"/Subtype /Image") == 3  # the panels, as pictures
    assert b"/FontFile2" in data and b"Helvetica" not in data  # the one font, embedded


@needs_pillow
def test_pictures_panels_and_legend_rows_must_agree_with_the_layout(tmp_path: Path) -> None:
    layout = plan_page(2, None, 3.5, 300, 4 / 3, True, 1)
    pngs = solid_pngs(tmp_path, layout)
    out = tmp_path / "fig.png"
    with pytest.raises(FigureError, match="the page has 2 panels but got 1 pictures and 2 panel descriptions"):
        compose_page(layout, pngs[:1], panels_of(2), [], out)
    with pytest.raises(FigureError, match="room for 1 legend bars, got 2"):
        compose_page(layout, pngs, panels_of(2), [TIME_BAR, TIME_BAR], out)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    with pytest.raises(FigureError, match=r"cannot read the panel picture .*broken\.png"):
        compose_page(layout, [pngs[0], broken], panels_of(2), [], out)
    with pytest.raises(FigureError, match="cannot write the figure"):
        compose_page(layout, pngs, panels_of(2), [], tmp_path / "missing" / "fig.png")
    assert not out.exists()


@pytest.mark.skipif(HAVE_PILLOW, reason="checks the message given when Pillow is missing")
def test_without_pillow_the_page_names_the_extra_to_install(tmp_path: Path) -> None:
    layout = plan_page(1, None, 3.5, 300, 1.0, False, 0)
    with pytest.raises(FigureError, match=re.escape("need Pillow and reportlab, not installed: pip install "
                                                    "'apollo_blender[figures]'")):
        check_page_libraries()
    with pytest.raises(FigureError, match=re.escape("page needs Pillow, not installed")):
        compose_page(layout, [tmp_path / "p.png"], panels_of(1), [], tmp_path / "fig.png")
    assert not (tmp_path / "fig.png").exists()


@needs_pillow
@needs_reportlab
def test_with_the_figures_extra_the_page_can_be_written() -> None:
    check_page_libraries(pdf=True)
    check_page_libraries(pdf=False)
