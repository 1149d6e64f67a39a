"""How ``apollo-blender`` parses: no abbreviated options anywhere, and a misspelled option is reported by the
(sub)command it was given to, with that command's usage and the closest valid option."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import pytest

from apollo_blender_core.cli import CommandParser, build_parser, main


def every_parser(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from every_parser(child)


def parse_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


def test_no_parser_accepts_abbreviations() -> None:
    parsers = list(every_parser(build_parser()))
    names = {p.prog for p in parsers}
    assert {"apollo-blender", "apollo-blender replay", "apollo-blender robot info", "apollo-blender session repair",
            "apollo-blender addon build"} <= names
    for parser in parsers:
        assert isinstance(parser, CommandParser) and parser.allow_abbrev is False, parser.prog


def test_a_misspelled_option_shows_the_subcommand_usage_and_the_closest_option(
    capsys: pytest.CaptureFixture[str],
) -> None:
    err = parse_error(["replay", "session.mcap", "--frame", "10:10"], capsys)
    assert err.startswith("usage: apollo-blender replay ")
    assert "error: unrecognized argument --frame; did you mean --frames?" in err


def test_nested_subcommands_report_their_own_usage(capsys: pytest.CaptureFixture[str]) -> None:
    err = parse_error(["robot", "info", "r.urdf", "--tre"], capsys)
    assert err.startswith("usage: apollo-blender robot info ")
    assert "error: unrecognized argument --tre; did you mean --tree?" in err
    err = parse_error(["robot", "fk", "r.urdf", "--package-pth=pkg=/x"], capsys)
    assert "usage: apollo-blender robot fk " in err and "did you mean --package-path?" in err


def test_top_level_and_unknown_words(capsys: pytest.CaptureFixture[str]) -> None:
    err = parse_error(["--verison"], capsys)
    assert err.startswith("usage: apollo-blender [-h]") and "did you mean --version?" in err
    err = parse_error(["robot", "info", "r.urdf", "extra"], capsys)
    assert "usage: apollo-blender robot info " in err and "error: unrecognized arguments: extra" in err
    err = parse_error(["robot", "info", "r.urdf", "--zzzzzz"], capsys)
    assert "error: unrecognized argument --zzzzzz\n" in err and "did you mean" not in err
