"""``apollo-blender figure``'s options: read into FigureOptions, and every mistake one ``error:`` line before any
input is read (no bpy, no ROS needed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from apollo_blender_core.cli import build_parser, main
from apollo_blender_core.cli.figure import figure_options
from apollo_blender_core.planning.figure.model import DEFAULT_DPI, DEFAULT_GHOSTS, PAPER_COLUMN_IN, FigureOptions


def options(*argv: str) -> FigureOptions:
    return figure_options(build_parser().parse_args(["figure", "in.mcap", "--render", "fig.png", *argv]))


def test_no_option_is_the_default_figure() -> None:
    assert options() == FigureOptions()
    assert (options().ghosts, options().width_in, options().dpi, options().legend) == (
        DEFAULT_GHOSTS, PAPER_COLUMN_IN, DEFAULT_DPI, True)


def test_every_figure_option_reaches_the_figure_options() -> None:
    read = options("--ghosts", "8", "--from", "1.5", "--to", "9", "--gradient", "#1f5fd6:f04d1a",
                   "--ghost-links", "wrist|tool", "--trail", "tool0", "--trail", "base_link", "--width", "7in",
                   "--dpi", "150", "--no-legend")
    assert read == FigureOptions(ghosts=8, from_s=1.5, to_s=9.0, gradient=("#1f5fd6", "f04d1a"),
                                 ghost_links="wrist|tool", trails=("tool0", "base_link"), width_in=7.0, dpi=150,
                                 legend=False)
    strip = options("--strip", "0,2, 4", "--columns", "2", "--labels", "reach, grasp,lift", "--fade")
    assert (strip.strip_s, strip.columns, strip.labels, strip.fade) == ((0.0, 2.0, 4.0), 2, ("reach", "grasp",
                                                                                          "lift"), True)
    views = options("--views", "iso,TOP", "--at", "4.5", "--width", "89mm")
    assert (views.views, views.at_s, views.width_in) == (("iso", "top"), (4.5,), pytest.approx(89 / 25.4))
    assert options("--no-trail").trails == ()


@pytest.mark.parametrize(("argv", "error"), [
    (["--ghosts", "0"], "--ghosts takes a whole number of at least 1, got '0'"),
    (["--at", "1,x"], "--at takes seconds >= 0 from the run's start, got 'x'"),
    (["--at", "2,2"], "--at 2,2: an instant is given twice"),
    (["--strip", "-1"], "--strip takes seconds >= 0 from the run's start, got '-1'"),
    (["--from", "3", "--to", "2"], "--to (2 s) must be after --from (3 s)"),
    (["--ghosts", "4", "--at", "1,2"], "--ghosts and --at both choose the instants; give one of them"),
    (["--fade", "--gradient", "000:fff"], "--fade and --gradient both colour the ghosts; give one of them"),
    (["--gradient", "blue"], "--gradient must be two colours FIRST:LAST"),
    (["--gradient", "blue:red"], "--gradient: colour 'blue'"),
    (["--ghost-links", "wrist("], "--ghost-links 'wrist(' is not a regular expression"),
    (["--views", "iso,back"], "--views takes names out of iso,front,side,top separated by commas"),
    (["--strip", "0,1", "--views", "iso"], "--strip and --views both choose the panels; give one of them"),
    (["--strip", "0,1,2", "--labels", "a,b"], "--labels gives 2 caption(s) for 3 --strip instants; give one per "
                                              "panel"),
    (["--labels", "a"], "--labels captions the panels of --strip or --views; give one of them"),
    (["--width", "wide"], "the width must be a length such as 3.5in"),
    (["--dpi", "0"], "--dpi takes a whole number of at least 1, got '0'"),
    (["--resolution", "640x480"], "the figure's panels render at the page's pixels: set --width and --dpi"),
], ids=lambda v: v[0] if isinstance(v, list) else None)
def test_a_bad_figure_option_is_one_error_line(argv: list[str], error: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    session = tmp_path / "in.mcap"
    session.write_bytes(b"")  # never read: the options fail first
    assert main(["figure", str(session), "--render", str(tmp_path / "fig.png"), *argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: {error}") and err.count("\n") == 1, err
    assert not (tmp_path / "fig.png").exists()


def test_the_figure_needs_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["figure", str(tmp_path / "in.mcap"), "--render", str(tmp_path / "fig.jpg")]) == 1
    assert capsys.readouterr().err == f"error: --render {tmp_path / 'fig.jpg'}: must end in .png\n"
    assert main(["figure", str(tmp_path / "in.mcap"), "--render", str(tmp_path / "f.png"), "-o",
                 str(tmp_path / "f.txt")]) == 1
    assert capsys.readouterr().err == f"error: -o {tmp_path / 'f.txt'}: must end in .blend\n"
    assert main(["figure", str(tmp_path / "missing.mcap"), "--render", str(tmp_path / "f.png")]) == 1
    assert capsys.readouterr().err.startswith(f"error: input {tmp_path / 'missing.mcap'} does not exist")
