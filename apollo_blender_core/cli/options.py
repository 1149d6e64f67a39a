"""The options that several entry points share, each defined once: its spellings, how its value is read, its help
and the error a bad value raises (:class:`~apollo_blender_core.errors.OptionError`, which the CLI prints as
``error: ...``).

Every ``apollo-blender`` subcommand (the ROS side's ``live`` and ``demo`` too) adds a shared option with
:meth:`Option.add`, so it is spelled, explained and read the same everywhere; the add-on's fields and the ROS
parameters read their values with the same functions (:func:`package_path_entry`, :func:`parse_resolution`...).
``tests/cli/test_option_vocabulary.py`` walks every parser and fails on an option that drifts from its definition.

A renamed option keeps its old spelling as a hidden alias (:func:`add_alias`) that works as the new one and says
so once on stderr (``note: --out is now -o/--output``).

Heavy imports happen inside the functions that need them, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from apollo_blender_core.errors import ApolloBlenderError, OptionError, OutputPathError
from apollo_blender_core.model.urdf import package_path_entry
from apollo_blender_core.planning.quality import (
    DEFAULT_QUALITY,
    ENGINES,
    QUALITIES,
    QUALITY_PRESETS,
    RenderQuality,
    parse_resolution,
    resolve_quality,
)
from apollo_blender_core.planning.replay_plan import parse_frame_range

#: The attribute of an argparse action that names the :class:`Option` it was added from.
OPTION_ATTRIBUTE = "shared_option"


@dataclass(frozen=True)
class Option:
    """One shared option.

    Attributes:
        flags: its spellings (``("-o", "--output")``), or its ``dest`` alone for a positional.
        help: the help text; for an option whose object differs per command (``-o``) a template with ``{what}``.
        parse: reads one value (argparse's ``type``); raises ``error``.
        error: what a bad value raises.
    """

    flags: tuple[str, ...]
    help: str
    metavar: str | None = None
    parse: Callable[[str], Any] | None = None
    action: str | type[argparse.Action] | None = None
    default: Any = None
    choices: Sequence[str] | None = None
    error: type[ApolloBlenderError] = OptionError

    @property
    def name(self) -> str:
        """The long spelling (``--output``), or the positional's name."""
        return self.flags[-1]

    @property
    def spelling(self) -> str:
        """``-o/--output``, as the deprecation notes write it."""
        return "/".join(self.option_strings)

    @property
    def option_strings(self) -> tuple[str, ...]:
        """Every flag argparse makes of it: a switch (``--decomposition``) also has its ``--no-`` form."""
        if self.action is argparse.BooleanOptionalAction:
            return (*self.flags, *(f"--no-{flag[2:]}" for flag in self.flags if flag.startswith("--")))
        return self.flags

    def help_for(self, what: str | None = None, note: str | None = None) -> str:
        """The help text, with ``{what}`` filled in and ``note`` (a command's own remark) after it."""
        text = self.help.format(what=what) if what is not None else self.help
        return f"{text}; {note}" if note else text

    def add(self, parser: argparse.ArgumentParser | argparse._ArgumentGroup, *, what: str | None = None,
            note: str | None = None, **overrides: Any) -> argparse.Action:
        """Add this option to ``parser``; ``what`` fills the help template, ``note`` follows the help, and
        ``overrides`` (``metavar``, ``default``, ``required``) adapt it to the command."""
        if "{what}" in self.help and what is None:
            raise TypeError(f"{self.name} needs what= for its help")
        kwargs: dict[str, Any] = {"help": self.help_for(what, note)}
        for key, value in (("metavar", self.metavar), ("type", self.parse), ("action", self.action),
                           ("default", self.default), ("choices", self.choices)):
            if value is not None:
                kwargs[key] = list(value) if isinstance(value, list) else value
        kwargs.update(overrides)
        action = parser.add_argument(*self.flags, **kwargs)
        setattr(action, OPTION_ATTRIBUTE, self)
        return action

    def read(self, text: str) -> Any:
        """One value as the option reads it (the add-on and the tests call this)."""
        return text if self.parse is None else self.parse(text)


class _Alias(argparse.Action):
    """An old spelling of an option: acts as the new one and says so on stderr, once per parser."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, target: argparse.Action, new: str,
                 **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.target, self.new, self.noted = target, new, False

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        if not self.noted:
            self.noted = True
            print(f"note: {option_string} is now {self.new}", file=sys.stderr)
        self.target(parser, namespace, values, self.target.option_strings[-1])


def add_alias(parser: argparse.ArgumentParser | argparse._ArgumentGroup, old: str, target: argparse.Action) -> None:
    """Keep ``old`` working as ``target`` (an action :meth:`Option.add` or ``add_argument`` returned), hidden from
    the help; using it prints ``note: OLD is now NEW`` once."""
    kwargs: dict[str, Any] = {"type": target.type} if target.type is not None else {}
    parser.add_argument(old, action=_Alias, target=target, new="/".join(target.option_strings), dest=target.dest,
                        nargs=target.nargs, metavar=target.metavar, help=argparse.SUPPRESS,
                        default=argparse.SUPPRESS, **kwargs)


class _PositionalAlias(argparse.Action):
    """An old positional spelling of an option (``repair IN OUT`` for ``repair IN -o OUT``); it keeps the value in
    its own destination, for :func:`require_output`."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, target: argparse.Action, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.target, self.noted = target, False

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        if values is None:  # not given
            return
        if not self.noted:
            self.noted = True
            print(f"note: {self.metavar} as a positional argument is now {'/'.join(self.target.option_strings)} "
                  f"{self.metavar}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_positional_alias(parser: argparse.ArgumentParser, metavar: str, target: argparse.Action) -> None:
    """Keep an optional trailing positional ``metavar`` working as ``target`` (``-o``), hidden from the help; using
    it prints ``note: OUT as a positional argument is now -o/--output OUT`` once. Read the two with
    :func:`require_output`."""
    parser.add_argument(f"positional_{target.dest}", action=_PositionalAlias, target=target, nargs="?",
                        metavar=metavar, help=argparse.SUPPRESS, default=None)


def require_output(args: argparse.Namespace, metavar: str) -> str:
    """``-o`` of a command that also takes it the old way, as a trailing positional (:func:`add_positional_alias`).

    Raises:
        OptionError: neither was given, or both.
    """
    positional = getattr(args, "positional_output", None)
    if positional is not None and args.output is not None:
        raise OptionError(f"give {metavar} once: as -o/--output {metavar}")
    output = positional if positional is not None else args.output
    if not output:
        raise OptionError(f"give -o {metavar}, where to write")
    return str(output)


def _xacro_arg_entry(entry: str) -> tuple[str, str]:
    """``"name:=value"`` (``name=value`` also accepted) -> ``("name", "value")``.

    Raises:
        OptionError: an entry without ``:=`` or ``=``, or with an empty name.
    """
    name, sep, value = entry.partition(":=")
    if not sep:
        name, sep, value = entry.partition("=")
    if not sep or not name.strip():
        raise OptionError(f"--xacro-arg {entry!r} is not of the form NAME:=VALUE")
    return name.strip(), value


def parse_xacro_args(entries: Sequence[str | tuple[str, str]]) -> dict[str, str]:
    """``["name:=value", ...]`` (or entries ``--xacro-arg`` already read) -> ``{name: value}``.

    Raises:
        OptionError: as ``--xacro-arg``.
    """
    return dict(_xacro_arg_entry(e) if isinstance(e, str) else e for e in entries)


def _count(flag: str) -> Callable[[str], int]:
    """A reader of whole numbers of at least 1 for ``flag``."""
    def read(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise OptionError(f"{flag} must be a whole number of at least 1, got {text!r}")
        return value

    read.__name__ = read.__qualname__ = f"read{flag.replace('-', '_')}"
    return read


def topic_names(text: str) -> list[str]:
    """``"/a,/b"`` -> ``["/a", "/b"]``: a list of topics as ``--displays`` and ``--topics`` take it (commas between
    names; spaces are read as commas too), each name made absolute."""
    return ["/" + name.lstrip("/") for name in text.replace(",", " ").split()]


# --- the robot -------------------------------------------------------------------------------------------------
ROBOT = Option(("urdf",), metavar="URDF", help="a .urdf/.xml/.xacro file or a URDD robot folder")
URDF = Option(("--urdf",), metavar="FILE",
              help="robot URDF/xacro to use instead of the input's robot_description (needed when it has none)")
URDD = Option(("--urdd",), metavar="DIR", help="a URDD robot folder to spawn instead of building one")
PACKAGE_PATH = Option(("--package-path",), action="append", default=[], metavar="PKG=DIR", parse=package_path_entry,
                      help="where ROS package PKG lives, for package:// URIs and $(find PKG); repeatable")
XACRO_ARG = Option(("--xacro-arg",), action="append", default=[], metavar="NAME:=VALUE", parse=_xacro_arg_entry,
                   help="an argument for a .xacro source; repeatable")

DECOMPOSITION = Option(("--decomposition",), action=argparse.BooleanOptionalAction,
                       help="build convex decompositions in the URDD, the slow step")
FIXED_FRAME = Option(("--fixed-frame",), metavar="FRAME", help="TF frame of the scene")

# --- what a command writes -------------------------------------------------------------------------------------
OUTPUT = Option(("-o", "--output"), help="write {what}", error=OutputPathError)

# --- frames and rendering --------------------------------------------------------------------------------------
FRAMES = Option(("--frames",), metavar="A:B", parse=parse_frame_range,
                help="frames to render, inclusive, Blender numbering from 1; negatives count from the end (-1:-1 = "
                     "the last frame, 10: = from frame 10 on)")
RESOLUTION = Option(("--resolution",), metavar="WxH", parse=parse_resolution,
                    help="render size in pixels (default: the quality's)")
QUALITY = Option(("--quality",), choices=QUALITIES, default=DEFAULT_QUALITY,
                 help="render preset: " + "; ".join(f"{name} {preset.describe()}"
                                                   for name, preset in QUALITY_PRESETS.items())
                      + f" (default: {DEFAULT_QUALITY})")
ENGINE = Option(("--engine",), choices=ENGINES,
                help="render engine (default: the quality's). Without a GPU, EEVEE runs on software OpenGL: a few "
                     "seconds per sample of a 640x360 frame (a draft, 4 samples: 10-20 s)")
SAMPLES = Option(("--samples",), parse=_count("--samples"), metavar="N",
                 help="render samples (default: the quality's; with another --engine, the quality's count for it: "
                      "eevee 4/16/64, cycles 16/64/64 at draft/preview/final)")
WORKERS = Option(("--workers",), parse=_count("--workers"), metavar="N",
                 help="the most worker processes (default: one per core)")
SCHEDULER = Option(("--scheduler",), metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://host:8786 (`dask scheduler` + `dask worker`)")

# --- what a picture shows --------------------------------------------------------------------------------------
TRAIL = Option(("--trail",), action="append", metavar="FRAME",
               help="draw the path of a TF frame's or robot link's origin, a tube coloured by time (repeatable)")
NO_TRAIL = Option(("--no-trail",), action="store_const",
                  help="no trail, not even the default one")
LEGEND = Option(("--legend",), action=argparse.BooleanOptionalAction,
                help="colour bars on the picture: each colour-mapped display's field, range and units (needs Pillow)")

# --- what a command prints -------------------------------------------------------------------------------------
QUIET = Option(("--quiet",), action="store_true", help="no progress bar, only the summary")
VERBOSE = Option(("-v", "--verbose"), action="store_true",
                 help="list every robot loading note (by default similar notes are counted in one line)")
JSON = Option(("--json",), action="store_true", help="print a JSON summary on stdout instead of text")

#: Every shared option, for the vocabulary test and the docs.
SHARED_OPTIONS: tuple[Option, ...] = (ROBOT, URDF, URDD, PACKAGE_PATH, XACRO_ARG, DECOMPOSITION, FIXED_FRAME, OUTPUT,
                                      FRAMES, RESOLUTION, QUALITY, ENGINE, SAMPLES, WORKERS, SCHEDULER, TRAIL,
                                      NO_TRAIL, LEGEND, QUIET, VERBOSE, JSON)


def add_robot_source_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional ``URDF`` (a URDF/xacro file or a URDD robot folder) with ``--package-path`` and
    ``--xacro-arg``; load the robot with :func:`~apollo_blender_core.cli.common.load_robot_from_args`."""
    ROBOT.add(parser)
    PACKAGE_PATH.add(parser)
    XACRO_ARG.add(parser)


def add_trail_arguments(parser: argparse.ArgumentParser, *, default: str) -> None:
    """``--trail FRAME`` (repeatable) into ``args.trail``, or ``--no-trail`` (an empty list); None when neither is
    given, the command's ``default`` (said in the help)."""
    group = parser.add_mutually_exclusive_group()
    TRAIL.add(group, note=f"default: {default}")
    NO_TRAIL.add(group, dest="trail", const=[])


def package_paths_of(args: argparse.Namespace) -> dict[str, Path]:
    """``{pkg: folder}`` from the ``--package-path`` entries of ``args`` (read and checked while parsing)."""
    from apollo_blender_core.model.urdf import parse_package_paths

    return parse_package_paths(getattr(args, "package_path", None) or [])


def add_quality_arguments(parser: argparse.ArgumentParser) -> None:
    """``--quality`` (a preset of engine, samples, resolution and look) with ``--engine``, ``--samples`` and
    ``--resolution`` over it; read them with :func:`quality_of`."""
    group = parser.add_argument_group("render quality")
    for option in (QUALITY, ENGINE, SAMPLES, RESOLUTION):
        option.add(group)


def quality_of(args: argparse.Namespace, _parse_resolution: object = None) -> RenderQuality:
    """The render settings :func:`add_quality_arguments` describes.

    Raises:
        RenderError: samples below 1.
    """
    resolution = args.resolution
    if isinstance(resolution, str):
        resolution = parse_resolution(resolution)
    return resolve_quality(args.quality, engine=args.engine, samples=args.samples, resolution=resolution)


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


__all__ = [
    "DECOMPOSITION", "ENGINE", "FIXED_FRAME", "FRAMES", "JSON", "LEGEND", "NO_TRAIL", "OPTION_ATTRIBUTE", "OUTPUT",
    "PACKAGE_PATH", "QUALITY", "QUIET", "RESOLUTION", "ROBOT", "SAMPLES", "SCHEDULER", "SHARED_OPTIONS", "TRAIL",
    "URDD", "URDF", "VERBOSE", "WORKERS", "XACRO_ARG", "Option", "add_alias", "add_positional_alias",
    "add_quality_arguments", "add_robot_source_arguments", "add_trail_arguments", "check_output_path",
    "package_paths_of", "parse_xacro_args", "quality_of",
    "require_output", "topic_names",
]
