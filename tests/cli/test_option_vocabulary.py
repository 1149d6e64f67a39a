"""One vocabulary: every subcommand's shared options (cli/options.py) are spelled, explained and read the same.

The walk covers the real ``apollo-blender`` parser, the ROS side's subcommands included, and fails on a new drift:
a shared option added by hand, spelled another way, with its own help, or reading its value its own way.
"""

from __future__ import annotations

import argparse
import importlib
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from apollo_blender_core.cli import CommandParser, build_parser, main
from apollo_blender_core.cli.options import (
    FRAMES,
    OPTION_ATTRIBUTE,
    OUTPUT,
    PACKAGE_PATH,
    RESOLUTION,
    SAMPLES,
    SHARED_OPTIONS,
    WORKERS,
    XACRO_ARG,
    Option,
    add_alias,
    package_paths_of,
)
from apollo_blender_core.errors import ApolloBlenderError

ROS_COMMANDS = {"live": "apollo_blender_ros.live.command", "demo": "apollo_blender_ros.demo.command"}


def full_parser() -> argparse.ArgumentParser:
    """The real top-level parser; the ROS side's subcommands added by hand where their entry points are not
    installed in this environment."""
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, module in ROS_COMMANDS.items():
        if name not in subparsers.choices:
            importlib.import_module(module).register(subparsers)
    return parser


def leaf_commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> Iterator[
        tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """``(command words, parser)`` of every command that takes options (the groups' own parsers too)."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            seen: set[int] = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:  # an alias of a command is the same parser
                    seen.add(id(sub))
                    yield from leaf_commands(sub, (*path, name))


def shared_option_of(action: argparse.Action) -> Option | None:
    """The shared option ``action`` spells or means (by a flag, or by its destination), if any."""
    for option in SHARED_OPTIONS:
        if action.option_strings:
            if set(action.option_strings) & set(option.flags):
                return option
        elif not option.name.startswith("-") and action.dest == option.name and action.metavar == option.metavar:
            return option
    return None


def _help_prefix(option: Option) -> str:
    return option.help.split("{what}")[0]


def vocabulary_problems(parser: argparse.ArgumentParser) -> list[str]:
    """Every place where ``parser`` (and its subcommands) drifts from the shared vocabulary, one line each."""
    problems: list[str] = []
    for path, command in leaf_commands(parser):
        where = " ".join(path) or "apollo-blender"
        for action in command._actions:
            if action.help == argparse.SUPPRESS:
                continue  # a deprecated alias (checked by behaviour below)
            option = shared_option_of(action)
            if option is None:
                continue
            name = "/".join(action.option_strings) or action.dest
            if getattr(action, OPTION_ATTRIBUTE, None) is not option:
                problems.append(f"{where}: {name} is written by hand; add it from its definition in cli/options.py")
            if action.option_strings and tuple(action.option_strings) != option.option_strings:
                problems.append(f"{where}: {name} is spelled {option.spelling} everywhere else")
            if not str(action.help).startswith(_help_prefix(option)):
                problems.append(f"{where}: {name} has its own help {action.help!r}")
            if action.type is not option.parse:
                problems.append(f"{where}: {name} reads its value its own way ({action.type!r})")
    return problems


def test_every_shared_option_reads_the_same_in_every_command() -> None:
    assert vocabulary_problems(full_parser()) == []


def _commands_with(option: Option) -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    return [(path, command) for path, command in leaf_commands(full_parser())
            if any(getattr(a, OPTION_ATTRIBUTE, None) is option for a in command._actions)]


def _filled(command: argparse.ArgumentParser, skip: argparse.Action) -> list[str]:
    """Placeholder values for the required arguments of ``command`` other than ``skip``."""
    argv: list[str] = []
    for action in command._actions:
        if action is skip or isinstance(action, argparse._SubParsersAction):
            continue
        if not action.option_strings and action.nargs in (None, 1):
            argv.append("placeholder")
        elif action.option_strings and action.required:
            argv += [action.option_strings[-1], "placeholder"]
    return argv


def _parse_through(option: Option, value: str | None) -> dict[str, Any]:
    """``value`` given to ``option`` in every command that has it -> {command: value read, or the error}."""
    outcomes: dict[str, Any] = {}
    for path, command in _commands_with(option):
        action = next(a for a in command._actions if getattr(a, OPTION_ATTRIBUTE, None) is option)
        given = [option.flags[-1]] if value is None else [f"{option.flags[-1]}={value}"]
        parser = full_parser()
        try:
            args = parser.parse_args([*path, *_filled(command, action), *given])
            outcomes[" ".join(path)] = getattr(args, action.dest)
        except ApolloBlenderError as exc:
            outcomes[" ".join(path)] = (type(exc).__name__, str(exc))
    return outcomes


@pytest.mark.parametrize(("option", "values"), [
    (PACKAGE_PATH, ["pkg={tmp}", "broken", "pkg={tmp}/missing"]),
    (XACRO_ARG, ["name:=value", "oops"]),
    (RESOLUTION, ["64x48", "64", "0x5"]),
    (FRAMES, ["-3:-1", "10:", "a:b", "5:2"]),
    (SAMPLES, ["16", "0", "many"]),
    (WORKERS, ["2", "0"]),
], ids=lambda v: v.name if isinstance(v, Option) else None)
def test_a_value_reads_the_same_through_every_command(option: Option, values: list[str], tmp_path: Path) -> None:
    assert len(_commands_with(option)) >= 2, f"{option.name} is shared"
    for template in values:
        value = template.format(tmp=tmp_path)
        outcomes = _parse_through(option, value)
        try:
            expected: Any = [option.read(value)] if option.action == "append" else option.read(value)
        except ApolloBlenderError as exc:
            expected = (type(exc).__name__, str(exc))
        assert outcomes == dict.fromkeys(outcomes, expected), value


def test_flags_read_the_same_through_every_command() -> None:
    for option in SHARED_OPTIONS:
        if option.action == "store_true":
            outcomes = _parse_through(option, None)
            assert outcomes and set(outcomes.values()) == {True}, option.name


def test_every_output_is_dash_o() -> None:
    """A command that writes one file or folder names it with -o/--output (old spellings only as aliases)."""
    for path, command in leaf_commands(full_parser()):
        flags = {flag for action in command._actions if action.help != argparse.SUPPRESS
                 for flag in action.option_strings}
        assert not flags & {"--out", "--no-progress", "--jobs"}, path
        positionals = [a.dest for a in command._actions if not a.option_strings
                       and not isinstance(a, argparse._SubParsersAction)]
        assert not {"output", "out", "folder"} & set(positionals), path


def _drifting_parser(**kwargs: Any) -> argparse.ArgumentParser:
    parser = CommandParser(prog="apollo-blender")
    subparsers = parser.add_subparsers(dest="command", parser_class=CommandParser)
    new = subparsers.add_parser("new")
    new.add_argument(*kwargs.pop("flags", ("--package-path",)), **kwargs)
    return parser


def test_a_hand_written_shared_option_is_flagged() -> None:
    hand_written = _drifting_parser(action="append", default=[], metavar="PKG=DIR",
                                    help="resolve package://PKG/... to DIR/... (repeatable)")
    problems = vocabulary_problems(hand_written)
    assert any("new: --package-path is written by hand" in p for p in problems)
    assert any("new: --package-path has its own help" in p for p in problems)
    assert any("new: --package-path reads its value its own way" in p for p in problems)
    respelled = _drifting_parser(flags=("--output",), help="write the scene")
    assert any("new: --output is spelled -o/--output everywhere else" in p for p in vocabulary_problems(respelled))


def test_a_shared_option_added_from_its_definition_passes() -> None:
    parser = CommandParser(prog="apollo-blender")
    PACKAGE_PATH.add(parser)
    OUTPUT.add(parser, what="the scene to this .blend file")
    assert vocabulary_problems(parser) == []


def test_an_alias_works_as_the_new_spelling_and_says_so_once(capsys: pytest.CaptureFixture[str]) -> None:
    parser = CommandParser(prog="apollo-blender")
    output = OUTPUT.add(parser, what="the files into this folder", default="demo")
    add_alias(parser, "--out", output)
    assert parser.parse_args(["--out", "a", "--out", "b"]).output == "b"
    assert capsys.readouterr().err == "note: --out is now -o/--output\n"
    assert parser.parse_args([]).output == "demo"
    assert not re.search(r"--out\b", parser.format_help())


def test_the_add_on_and_the_ros_parameters_read_package_paths_as_the_cli(tmp_path: Path) -> None:
    from apollo_blender_core.addon import parse_package_paths as addon_package_paths

    topics = pytest.importorskip("apollo_blender_ros.topics")

    def cli(entry: str) -> dict[str, Path]:
        return package_paths_of(full_parser().parse_args(["robot", "info", "r.urdf", "--package-path", entry]))

    good = f"a={tmp_path}"
    assert addon_package_paths(f"{good}; b={tmp_path}\n") == {**cli(good), "b": tmp_path.resolve()}
    assert topics.parse_package_paths([good]) == (tuple(cli(good).items()), ())
    for bad in ("broken", "=x", f"a={tmp_path / 'missing'}"):
        with pytest.raises(ApolloBlenderError) as error:
            cli(bad)
        expected = "^" + re.escape(str(error.value)) + "$"
        with pytest.raises(type(error.value), match=expected):
            addon_package_paths(bad)
        if "=" in bad:  # an entry without one is a folder of packages to the recorder
            with pytest.raises(type(error.value), match=expected):
                topics.parse_package_paths([bad])


def test_a_bad_value_is_one_error_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["render", "s.blend", "-o", "out.mp4", "--resolution", "big"]) == 1
    err = capsys.readouterr().err
    assert err == "error: the resolution must be WIDTHxHEIGHT, e.g. 1280x720; got 'big'\n"


def test_topic_lists_take_commas_as_displays_does(capsys: pytest.CaptureFixture[str]) -> None:
    from apollo_blender_core.cli.options import topic_names

    assert topic_names("/scan,map, /tf") == ["/scan", "/map", "/tf"] == topic_names("/scan map /tf")
    live = pytest.importorskip("apollo_blender_ros.live.command")
    parser = full_parser()
    args = parser.parse_args(["live", "--topics", "/joint_states,robot_description"])
    assert live.topics_of(args) == ["/joint_states", "/robot_description"] and capsys.readouterr().err == ""
    old = parser.parse_args(["live", "--topics", "/joint_states", "/robot_description"])
    assert live.topics_of(old) == ["/joint_states", "/robot_description"]
    assert capsys.readouterr().err == "note: --topics A B is now --topics A,B\n"


def test_a_switch_reads_both_ways_in_every_command() -> None:
    from apollo_blender_core.cli.options import DECOMPOSITION

    on = _parse_through(DECOMPOSITION, None)
    assert set(on) == {"urdd build", "replay", "figure"} and set(on.values()) == {True}
    for path, command in _commands_with(DECOMPOSITION):
        action = next(a for a in command._actions if getattr(a, OPTION_ATTRIBUTE, None) is DECOMPOSITION)
        args = full_parser().parse_args([*path, *_filled(command, action), "--no-decomposition"])
        assert args.decomposition is False, path


def test_live_checks_its_output_as_replay_does(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("apollo_blender_ros.live.command")
    errors = []
    for command in (["live"], ["replay", "in.mcap"]):
        assert main([*command, "-o", str(tmp_path / "x.txt")]) == 1
        errors.append(capsys.readouterr().err)
    assert errors == [f"error: -o {tmp_path / 'x.txt'}: must end in .blend\n"] * 2


REPLAY_ONLY = {"--camera", "--start", "--end", "--speed", "--frames", "--chunk"}  # a figure plans its own


def test_figure_takes_replays_options_as_replay_reads_them() -> None:
    parser = full_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))

    def actions(name: str) -> dict[str, argparse.Action]:
        return {flag: action for action in subparsers.choices[name]._actions for flag in action.option_strings}

    replay, figure = actions("replay"), actions("figure")
    assert set(replay) - set(figure) == REPLAY_ONLY
    own_help = {"-h", "--help", "-o", "--output", "--render", "--legend", "--no-legend", "--trail", "--workers"}
    for flag in set(replay) - REPLAY_ONLY - own_help:  # the same option, its help only saying what differs
        one, other = replay[flag], figure[flag]
        assert (one.help, one.type, one.default, one.choices) == (other.help, other.type, other.default,
                                                                  other.choices), flag


def test_trails_and_legends_read_the_same_in_replay_and_figure() -> None:
    from apollo_blender_core.cli.options import LEGEND, NO_TRAIL, TRAIL

    assert _parse_through(TRAIL, "tool0") == {"replay": ["tool0"], "figure": ["tool0"]}
    assert _parse_through(NO_TRAIL, None) == {"replay": [], "figure": []}
    assert _parse_through(LEGEND, None) == {"replay": True, "figure": True}
    defaults, off = {}, {}
    for path, command in _commands_with(LEGEND):
        legend = next(a for a in command._actions if getattr(a, OPTION_ATTRIBUTE, None) is LEGEND)
        argv = [*path, *_filled(command, legend)]
        defaults[" ".join(path)] = full_parser().parse_args(argv).legend
        off[" ".join(path)] = full_parser().parse_args([*argv, "--no-legend"]).legend
    assert defaults == {"replay": False, "figure": True}  # a figure's legend is on unless --no-legend
    assert off == {"replay": False, "figure": False}
