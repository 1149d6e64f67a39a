"""``apollo-blender figure`` end to end with real bpy on a tiny recorded arm: the default figure (6 ghosts, the
tool's trail, the legend) in the saved .blend, the PNG and PDF of one page, the page's width, ``--json``, strips,
the farm, and bad input as one ``error:`` line."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("bpy", reason="the figure renders with Blender's bpy module")
pytest.importorskip("PIL", reason="the figure's page needs the figures extra (Pillow)")
pytest.importorskip("reportlab", reason="the figure's PDF needs the figures extra (reportlab)")

from support.arm_session import SECONDS, write_arm_session

from apollo_blender_core.cli import main
from apollo_blender_core.planning.figure.model import DEFAULT_GHOSTS

pytestmark = pytest.mark.slow
SMALL = ["--width", "2in", "--dpi", "100", "--quiet"]  # 200 px wide pages, Workbench (the preview quality)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_arm_session(tmp_path_factory.mktemp("arm") / "arm.mcap")


def figure(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    """Run ``figure ... --json``; its summary."""
    code = main(["figure", *argv, *SMALL, "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary: dict[str, Any] = json.loads(captured.out)
    return summary


def page_pixels(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int16)


@pytest.fixture(scope="module")
def default_figure(session: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """The figure made without figure options, its scene saved: ``(folder, --json summary)``."""
    folder = tmp_path_factory.mktemp("default")
    out = io.StringIO()  # a module fixture cannot take capsys
    with contextlib.redirect_stdout(out):
        code = main(["figure", str(session), "--render", str(folder / "fig.png"), "-o", str(folder / "fig.blend"),
                     *SMALL, "--json"])
    assert code == 0
    return folder, json.loads(out.getvalue())


def test_the_default_figure_is_six_ghosts_the_tools_trail_and_the_legend(
        default_figure: tuple[Path, dict[str, Any]]) -> None:
    import bpy

    folder, summary = default_figure
    assert summary["kind"] == "ghosts" and summary["trails"] == ["tool"]
    assert summary["instants_s"] == pytest.approx(np.linspace(0.0, SECONDS, DEFAULT_GHOSTS))
    assert [bar["title"] for bar in summary["legend"]] and all("time, s" in bar["title"] for bar in summary["legend"])
    bpy.ops.wm.open_mainfile(filepath=str(folder / "fig.blend"), load_ui=False)
    ghost_times = {round(float(obj["apollo_time_s"]), 6) for obj in bpy.data.objects
                   if "apollo_time_s" in obj and obj.get("apollo_link") is not None}
    assert len(ghost_times) == DEFAULT_GHOSTS
    assert sorted(ghost_times) == pytest.approx(summary["instants_s"])
    trails = {obj.get("apollo_trail") for obj in bpy.data.objects if "apollo_trail" in obj}
    assert trails == {"tool"}
    assert bpy.context.scene.camera is not None and bpy.context.scene.camera.name.startswith("figure/camera/")


def test_the_page_is_a_png_and_a_pdf_of_the_same_size(default_figure: tuple[Path, dict[str, Any]]) -> None:
    folder, summary = default_figure
    png, pdf = folder / "fig.png", folder / "fig.pdf"
    assert (summary["figure"], summary["pdf"], summary["scene"]) == (str(png), str(pdf), str(folder / "fig.blend"))
    width, height = summary["size_px"]
    assert page_pixels(png).shape == (height, width, 3)
    assert width == 2 * 100  # --width 2in at --dpi 100
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", pdf.read_bytes())
    assert box is not None and pdf.read_bytes().startswith(b"%PDF")
    assert (float(box.group(1)), float(box.group(2))) == pytest.approx((width / 100 * 72, height / 100 * 72), abs=0.5)


def test_a_strip_is_as_wide_as_its_columns_of_panels_and_margins(session: Path, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "strip.png"
    summary = figure(capsys, str(session), "--render", str(png), "--strip", "0,0.5,1,1.5", "--columns", "2",
                     "--labels", "a,b,c,d", "--width", "3in")
    width, height = page_pixels(png).shape[1], page_pixels(png).shape[0]
    panel_w = summary["panel_px"][0]
    assert (summary["columns"], summary["rows"]) == (2, 2)
    assert width == 2 * panel_w + 2 * summary["margin_px"] + summary["gutter_px"] == summary["size_px"][0]
    assert [height] == [summary["size_px"][1]]
    assert [p["camera"] for p in summary["panels"]] == ["figure"] * 4  # one camera for every panel
    assert [p["label"] for p in summary["panels"]] == ["t = 0.0 s", "t = 0.5 s", "t = 1.0 s", "t = 1.5 s"]
    assert [p["caption"] for p in summary["panels"]] == ["a", "b", "c", "d"]
    pixels = page_pixels(png)
    assert (pixels < 200).any(axis=2).mean() > 0.05, "the panels and labels are drawn, not a blank page"


def test_the_panels_render_alike_on_the_farm(session: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed", reason="needs the render extra (dask[distributed])")
    here, farm = tmp_path / "here.png", tmp_path / "farm.png"
    strip = ["--strip", "0.5,1.5", "--samples", "1"]
    figure(capsys, str(session), "--render", str(here), *strip)
    summary = figure(capsys, str(session), "--render", str(farm), *strip, "--workers", "2", "--threads", "1")
    assert summary["figure"] == str(farm) and not (tmp_path / ".farm.figure.blend").exists()
    assert np.abs(page_pixels(here) - page_pixels(farm)).max() <= 2


@pytest.mark.parametrize(("argv", "error"), [
    (["--at", "0.5,7"], "error: --at 7 s is outside the figure's span"),
    (["--strip", "0,1", "--labels", "a,b,c"], "error: --labels gives 3 caption(s) for 2 --strip instants"),
    (["--views", "iso,top", "--at", "1", "--labels", "a"], "error: --labels gives 1 caption(s) for 2 --views"),
    (["--strip", "0,0.5,1,1.5", "--width", "0.5in"], "error: a page 0.5 in wide at 100 dpi (50 px) is too narrow"),
], ids=["at-outside", "labels-count", "views-labels", "narrow-page"])
def test_bad_figure_input_is_one_error_line(session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            argv: list[str], error: str) -> None:
    png = tmp_path / "fig.png"
    code = main(["figure", str(session), "--render", str(png), *SMALL, *argv])
    err = capsys.readouterr().err
    assert code == 1 and error in err and "Traceback" not in err, err
    assert not png.exists() and not png.with_suffix(".pdf").exists()


def test_a_trail_that_cannot_be_drawn_is_a_warning_and_the_figure_is_made(
        session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "fig.png"
    assert main(["figure", str(session), "--render", str(png), *SMALL, "--trail", "elbow_link"]) == 0
    out = capsys.readouterr().out
    assert "warning: --trail elbow_link: neither a robot link" in out and "; no trail" in out
    assert png.is_file() and png.with_suffix(".pdf").is_file()
