"""Argument definitions shared by the ``apollo-blender`` subcommand modules, so each option means and reads the
same everywhere: ``--package-path PKG=DIR``, ``--xacro-arg NAME:=VALUE``, the robot source, ``--json`` and the
command groups that only print their help.

Heavy imports (the robot model, URDF parsing) happen inside the functions that need them, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from apollo_blender_core.errors import OutputPathError, URDFError
from apollo_blender_core.planning.quality import (
    DEFAULT_QUALITY,
    ENGINES,
    QUALITIES,
    QUALITY_PRESETS,
    RenderQuality,
    resolve_quality,
)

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


def check_output_path(path: str | os.PathLike[str], *, kind: Literal["file", "folder"] = "file",
                      suffixes: Sequence[str] = (), option: str = "-o") -> Path:
    """``path`` as an absolute path, once it is sure a command can write it there; call it before any work.

    A ``file`` must not be a folder, a ``folder`` not a file; an existing one must be writable; otherwise the
    nearest existing folder above it must be a folder where a file can be created (tried with a scratch file that
    is removed at once: that also catches read-only and virtual file systems such as /proc). Nothing else is
    created. ``suffixes`` (lower case, with the dot): the file name must end in one of them.

    Raises:
        OutputPathError: naming ``option``, the path and the reason.
    """
    out = Path(os.path.abspath(Path(path).expanduser()))

    def fail(reason: str) -> OutputPathError:
        return OutputPathError(f"{option} {path}: {reason}")

    if suffixes and out.suffix.lower() not in suffixes:
        raise fail(f"must end in {' or '.join(suffixes)}")
    if out.exists():
        if kind == "file" and out.is_dir():
            raise fail("is a folder; give a file name")
        if kind == "folder" and not out.is_dir():
            raise fail("is a file; give a folder")
        if not os.access(out, os.W_OK):
            raise fail("is not writable (no permission)")
        if kind == "file":
            return out
    parent = out if out.is_dir() else out.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise fail(f"{parent} is a file, so no folder can be made under it")
    try:
        handle, scratch = tempfile.mkstemp(prefix=".apollo_write_check_", dir=parent)
    except OSError as exc:
        raise fail(f"cannot create files in {parent} ({exc.strerror or exc})") from None
    os.close(handle)
    os.unlink(scratch)
    return out


def add_quality_arguments(parser: argparse.ArgumentParser) -> None:
    """``--quality`` (a preset of engine, samples, resolution and look) with ``--engine``, ``--samples`` and
    ``--resolution`` over it; read them with :func:`quality_of`."""
    presets = "; ".join(f"{name} {preset.describe()}" for name, preset in QUALITY_PRESETS.items())
    group = parser.add_argument_group("render quality")
    group.add_argument("--quality", choices=QUALITIES, default=DEFAULT_QUALITY,
                       help=f"render preset: {presets} (default: {DEFAULT_QUALITY})")
    group.add_argument("--engine", choices=ENGINES,
                       help="render engine (default: the quality's). Without a GPU, EEVEE runs on software OpenGL: "
                            "a few seconds per sample of a 640x360 frame (a draft, 4 samples: 10-20 s)")
    group.add_argument("--samples", type=int, metavar="N",
                       help="render samples (default: the quality's; with another --engine, the quality's count "
                            "for it: eevee 4/16/64, cycles 16/64/64 at draft/preview/final)")
    group.add_argument("--resolution", metavar="WxH", help="render size (default: the quality's)")


def quality_of(args: argparse.Namespace, parse_resolution: Callable[[str], tuple[int, int]]) -> RenderQuality:
    """The render settings :func:`add_quality_arguments` describes; ``parse_resolution`` reads ``WxH``.

    Raises:
        RenderError: samples below 1 (and whatever ``parse_resolution`` raises).
    """
    resolution = None if args.resolution is None else parse_resolution(args.resolution)
    return resolve_quality(args.quality, engine=args.engine, samples=args.samples, resolution=resolution)


def add_verbose_argument(parser: argparse.ArgumentParser) -> None:
    """``-v/--verbose`` into ``args.verbose``: every note of the robot loader, one per line."""
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="list every robot loading note (by default similar notes are counted in one line)")
