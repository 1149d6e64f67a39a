"""Helpers of the ``apollo-blender`` subcommand modules: command groups that only print their help, and loading the
robot the shared robot options describe. The shared options themselves are defined once in
:mod:`apollo_blender_core.cli.options`; the ``add_*`` functions here add them under their old names.

Heavy imports (the robot model, URDF parsing) happen inside the functions that need them, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from apollo_blender_core.cli.options import (
    JSON,
    PACKAGE_PATH,
    VERBOSE,
    XACRO_ARG,
    add_quality_arguments,
    add_robot_source_arguments,
    check_output_path,
    package_paths_of,
    parse_xacro_args,
    quality_of,
)

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot

__all__ = [
    "add_command_group", "add_json_argument", "add_package_path_argument", "add_quality_arguments",
    "add_robot_source_arguments", "add_verbose_argument", "add_xacro_arg_argument", "check_output_path",
    "load_robot_from_args", "package_paths_of", "parse_xacro_args", "print_help", "quality_of", "stdout_on_stderr",
]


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


def add_package_path_argument(parser: argparse.ArgumentParser) -> None:
    """``--package-path PKG=DIR`` (repeatable); read it with :func:`package_paths_of`."""
    PACKAGE_PATH.add(parser)


def add_xacro_arg_argument(parser: argparse.ArgumentParser) -> None:
    """``--xacro-arg NAME:=VALUE`` (repeatable); read it with :func:`parse_xacro_args`."""
    XACRO_ARG.add(parser)


def add_json_argument(parser: argparse.ArgumentParser) -> None:
    """``--json`` (a flag) into ``args.json``."""
    JSON.add(parser)


def add_verbose_argument(parser: argparse.ArgumentParser) -> None:
    """``-v/--verbose`` into ``args.verbose``: every note of the robot loader, one per line."""
    VERBOSE.add(parser)


@contextlib.contextmanager
def stdout_on_stderr(enabled: bool = True) -> Iterator[None]:
    """While ``enabled``, whatever is written to stdout (Blender's C code too, past ``sys.stdout``) goes to stderr,
    so that a ``--json`` summary printed afterwards is all stdout holds."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        ctypes.CDLL(None).fflush(None)  # C stdio buffers, so nothing held leaks onto stdout after the restore
        os.dup2(saved, 1)
        os.close(saved)


def load_robot_from_args(args: argparse.Namespace) -> Robot:
    """The robot :func:`add_robot_source_arguments` describes.

    Raises:
        URDFError: the source cannot be loaded.
    """
    from apollo_blender_core.urdd.robots import load_robot

    return load_robot(args.urdf, package_paths=package_paths_of(args), xacro_args=parse_xacro_args(args.xacro_arg))
