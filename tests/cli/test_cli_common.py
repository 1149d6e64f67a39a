"""The argument helpers every subcommand shares: one meaning of --package-path, --xacro-arg and command groups."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from apollo_blender_core.cli import main
from apollo_blender_core.cli.common import (
    add_package_path_argument,
    add_robot_source_arguments,
    package_paths_of,
    parse_xacro_args,
)
from apollo_blender_core.errors import OptionError


def test_xacro_args_accept_both_forms_and_name_bad_entries() -> None:
    assert parse_xacro_args(["a:=1", "b=x=y", " c :="]) == {"a": "1", "b": "x=y", "c": ""}
    with pytest.raises(OptionError, match="'oops' is not of the form NAME:=VALUE"):
        parse_xacro_args(["oops"])
    with pytest.raises(OptionError, match="not of the form"):
        parse_xacro_args([":=1"])


def test_package_paths_parse_the_same_for_every_parser(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    add_robot_source_arguments(parser)
    args = parser.parse_args(["r.urdf", "--package-path", f"p={tmp_path}", "--package-path", f"q={tmp_path}"])
    assert package_paths_of(args) == {"p": tmp_path.resolve(), "q": tmp_path.resolve()}
    bare = argparse.ArgumentParser()
    add_package_path_argument(bare)
    assert bare._actions[-1].help == "where ROS package PKG lives, for package:// URIs and $(find PKG); repeatable"
    with pytest.raises(OptionError, match="folder '/no/such/dir' does not exist"):
        package_paths_of(bare.parse_args(["--package-path", "p=/no/such/dir"]))


@pytest.mark.parametrize("argv", [["robot", "info", "r.urdf"], ["urdd", "build", "r.urdf", "-o", "out"],
                                  ["convert", "bag", "-o", "s.mcap"]])
def test_a_bad_package_path_is_one_error_line_in_every_command(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--package-path", "broken"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: package path 'broken' is not of the form PKG=DIR") and "Traceback" not in err


@pytest.mark.parametrize("group", ["robot", "urdd", "session"])
def test_a_command_group_alone_prints_its_help(group: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([group]) == 2
    assert f"usage: apollo-blender {group}" in capsys.readouterr().out
