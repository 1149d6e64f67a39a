"""Argument definitions shared by the ``apollo-blender`` subcommand modules, so each option means and reads the
same everywhere: ``--package-path PKG=DIR``, ``--xacro-arg NAME:=VALUE``, the robot source, ``--json`` and the
command groups that only print their help.

Heavy imports (the robot model, URDF parsing) happen inside the functions that need them, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apollo_blender_core.errors import URDFError

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot

#: What ``--package-path`` resolves, by default: mesh URIs and xacro's ``$(find PKG)``.
PACKAGE_PATH_USES = "package:// URIs and $(find PKG)"


def add_command_group(
    subparsers: argparse._SubParsersAction[Any], name: str, *, help: str, dest: str, metavar: str
) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction[Any]]:
    """A command that holds subcommands (``robot``, ``urdd``, ``session``); given alone it prints its help and the
    exit code is 2. Returns the command's parser and the action to add its subcommands to."""
    parser = subparsers.add_parser(name, help=help)
    commands = parser.add_subparsers(dest=dest, metavar=metavar)
    parser.set_defaults(func=lambda args: print_help(parser))
    return parser, commands


def print_help(parser: argparse.ArgumentParser) -> int:
    """Print ``parser``'s help; the exit code of a command given without its subcommand (2)."""
    parser.print_help()
    return 2


def add_package_path_argument(parser: argparse.ArgumentParser, *, uses: str = PACKAGE_PATH_USES) -> None:
    """``--package-path PKG=DIR`` (repeatable) into ``args.package_path``; read it with :func:`package_paths_of`.

    Args:
        uses: what the folders are used for, shown in the help.
    """
    parser.add_argument(
        "--package-path",
        action="append",
        default=[],
        metavar="PKG=DIR",
        help=f"where ROS package PKG lives, for {uses}; repeatable",
    )


def package_paths_of(args: argparse.Namespace) -> dict[str, Path]:
    """``{pkg: folder}`` from the ``--package-path`` entries of ``args``.

    Raises:
        URDFError: an entry that is not ``PKG=DIR`` or names a folder that does not exist.
    """
    from apollo_blender_core.model.urdf import parse_package_paths

    return parse_package_paths(args.package_path)


def add_xacro_arg_argument(parser: argparse.ArgumentParser) -> None:
    """``--xacro-arg NAME:=VALUE`` (repeatable) into ``args.xacro_arg``; read it with :func:`parse_xacro_args`."""
    parser.add_argument(
        "--xacro-arg",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="an argument for a .xacro source; repeatable",
    )


def parse_xacro_args(entries: list[str]) -> dict[str, str]:
    """``["name:=value", ...]`` (``name=value`` also accepted) -> ``{name: value}``.

    Raises:
        URDFError: an entry without ``:=`` or ``=``, or with an empty name.
    """
    result: dict[str, str] = {}
    for entry in entries:
        name, sep, value = entry.partition(":=")
        if not sep:
            name, sep, value = entry.partition("=")
        if not sep or not name.strip():
            raise URDFError(f"--xacro-arg {entry!r} is not of the form NAME:=VALUE")
        result[name.strip()] = value
    return result


def add_robot_source_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional ``URDF`` (a URDF/xacro file or a URDD robot folder) with ``--package-path`` and
    ``--xacro-arg``; load the robot with :func:`load_robot_from_args`."""
    parser.add_argument("urdf", metavar="URDF", help="a .urdf/.xml/.xacro file or a URDD robot folder")
    add_package_path_argument(parser)
    add_xacro_arg_argument(parser)


def load_robot_from_args(args: argparse.Namespace) -> Robot:
    """The robot :func:`add_robot_source_arguments` describes.

    Raises:
        URDFError: the source cannot be loaded, or a bad ``--package-path``/``--xacro-arg``.
    """
    from apollo_blender_core.urdd.robots import load_robot

    return load_robot(args.urdf, package_paths=package_paths_of(args), xacro_args=parse_xacro_args(args.xacro_arg))


def add_json_argument(parser: argparse.ArgumentParser, *, help: str = "print JSON instead of text") -> None:
    """``--json`` (a flag) into ``args.json``."""
    parser.add_argument("--json", action="store_true", help=help)
