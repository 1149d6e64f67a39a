"""``apollo-blender``: one command, several subcommands, each registered by its own module.

A subcommand module exposes ``register(subparsers)``, adding parsers whose ``func(args) -> int`` does the work.
The core's own modules are listed here; other packages (the ROS side's ``demo``) add theirs through the
``apollo_blender.commands`` entry-point group, so the core never imports them by name.
Modules import their heavy dependencies inside ``func``, so ``--help`` stays fast. User mistakes surface as
``error: ...`` on stderr and a non-zero exit code, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from apollo_blender_core.errors import ApolloBlenderError

# Subcommand modules, in the order their commands appear in --help.
SUBCOMMAND_MODULES = (
    "apollo_blender_core.cli.robot",
    "apollo_blender_core.cli.urdd",
    "apollo_blender_core.cli.session",
    "apollo_blender_core.cli.replay",
)
COMMAND_ENTRY_POINTS = "apollo_blender.commands"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="apollo-blender",
        description="Turn what a ROS 2 robot did into Blender scenes, figures and videos.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    for entry_point in sorted(entry_points(group=COMMAND_ENTRY_POINTS), key=lambda ep: ep.name):
        entry_point.load()(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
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
