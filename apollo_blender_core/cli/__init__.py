"""``apollo-blender``: one command, several subcommands, each registered by its own module.

A subcommand module exposes ``register(subparsers)``, adding parsers whose ``func(args) -> int`` does the work.
The core's own modules are listed here; other packages (the ROS side's ``demo``) add theirs through the
``apollo_blender.commands`` entry-point group, so the core never imports them by name.
Modules import their heavy dependencies inside ``func``, so ``--help`` stays fast. User mistakes surface as
``error: ...`` on stderr and a non-zero exit code, never as a traceback. Every parser is a :class:`CommandParser`:
no abbreviated options, and an unknown option is reported with the usage of the (sub)command it was given to.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from typing import Any

from apollo_blender_core.errors import ApolloBlenderError

# Subcommand modules, in the order their commands appear in --help.
SUBCOMMAND_MODULES = (
    "apollo_blender_core.cli.robot",
    "apollo_blender_core.cli.urdd",
    "apollo_blender_core.cli.session",
    "apollo_blender_core.cli.replay",
    "apollo_blender_core.cli.figure",
    "apollo_blender_core.cli.addon_build",
    "apollo_blender_core.cli.render",
)
COMMAND_ENTRY_POINTS = "apollo_blender.commands"


class CommandParser(argparse.ArgumentParser):
    """The parser of ``apollo-blender`` and, passed down as ``parser_class``, of every subcommand below it.

    Options are never abbreviated (``--frame`` is an error, not ``--frames``), and each parser rejects the
    arguments it does not know itself, so the error shows that (sub)command's usage and the closest option.
    Its :meth:`parse_known_args` therefore never returns leftovers.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[Any, list[str]]:
        parsed, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(self.unrecognized_message(extras))
        return parsed, extras

    def unrecognized_message(self, extras: Sequence[str]) -> str:
        """``unrecognized argument --frame; did you mean --frames?`` for each unknown option in ``extras``."""
        options = [option for action in self._actions for option in action.option_strings]
        problems = []
        for arg in extras:
            name = arg.split("=", 1)[0]
            if name.startswith("-") and len(name) > 1:
                close = difflib.get_close_matches(name, options, n=1)
                problems.append(f"unrecognized argument {name}" + (f"; did you mean {close[0]}?" if close else ""))
        return "; ".join(problems) or f"unrecognized arguments: {' '.join(extras)}"


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(
        prog="apollo-blender",
        description="Turn what a ROS 2 robot did into Blender scenes, figures and videos.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CommandParser)
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    for entry_point in sorted(entry_points(group=COMMAND_ENTRY_POINTS), key=lambda ep: ep.name):
        entry_point.load()(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)  # shared options read their values here (cli/options.py)
        func = getattr(args, "func", None)
        if func is None:
            parser.print_help()
            return 2
        return int(func(args) or 0)
    except ApolloBlenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("apollo_blender")
    except PackageNotFoundError:
        return "unknown"


if __name__ == "__main__":
    sys.exit(main())
