"""Write docs/cli.md from the ``apollo-blender`` argparse parser, so the CLI reference always matches ``--help``.

Usage: ``.venv/bin/python tools/gen_cli_docs.py`` (rewrites docs/cli.md) or ``--check`` (exit 1 when stale).
tests/test_docs.py runs the check. Help text is formatted at a fixed width so the output does not depend on the
terminal; argparse's layout changes a little between Python versions, so the page records the version it used.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from generated_doc import write_or_check

ROOT = Path(__file__).resolve().parents[1]
CLI_DOC = ROOT / "docs" / "cli.md"
HELP_WIDTH = 100
HEADER = """# CLI reference

Generated from the argparse parser by `tools/gen_cli_docs.py` (Python {python}); `tests/test_docs.py` fails when
this page and `--help` disagree. Regenerate it with `.venv/bin/python tools/gen_cli_docs.py`.

Besides `apollo-blender`, the package installs the ROS 2 executables `apollo-blender-record` (also
`ros2 run apollo_blender recorder`) and `demo_publisher` (`ros2 run apollo_blender demo_publisher`); they take
`--ros-args -p name:=value` like any ROS node (see [the recorder](recorder.md)).

Progress goes to stderr: a live bar on a terminal, and a few plain lines (no carriage returns or escape codes)
when stderr is a file, a pipe or a CI log; `--quiet` turns it off.

## One vocabulary

An option that several commands take is defined once (`apollo_blender_core/cli/options.py`) and is spelled,
explained and read the same in each: the robot (`URDF`, `--urdf`, `--urdd`), `--package-path PKG=DIR` (the folder
must exist; the add-on's and the recorder's package paths are read the same way), `--xacro-arg NAME:=VALUE`,
`-o/--output` for whatever a command writes, `--frames A:B`, `--resolution WxH`, `--quality`/`--engine`/`--samples`,
`--workers`/`--scheduler`, `--quiet`, `-v/--verbose` and `--json` (a JSON summary on stdout instead of text).
Lists of topics take commas (`--displays /scan,/map`, `--topics /joint_states,/tf`); switches that can go either
way take both forms (`--decomposition`/`--no-decomposition`, `--meshes`/`--no-meshes`). `convert` is also
`session convert`.

Renamed options keep their old spelling, which works as before and prints one line on stderr, e.g.
`note: --out is now -o/--output`:

| old | now |
|---|---|
| `demo --out DIR` | `demo -o DIR` |
| `urdd build --no-progress` | `urdd build --quiet` |
| `urdd build --jobs N` | `urdd build --workers N` |
| `urdd build --cache-dir DIR` | `urdd build --decomposition-cache DIR` (`replay --cache-dir` is the URDD cache) |
| `urdd build --no-cache` | `urdd build --no-decomposition-cache` |
| `session repair IN OUT` | `session repair IN -o OUT` |
| `session extract-assets SESSION DIR` | `session extract-assets SESSION -o DIR` |
| `live --topics A B` | `live --topics A,B` |
"""


def _subcommands(parser: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """(name, parser) of every sub-parser below ``parser``, depth first, in --help order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield name, child
                for sub_name, grandchild in _subcommands(child):
                    yield f"{name} {sub_name}", grandchild


def cli_reference() -> str:
    """The text of docs/cli.md for the current parser."""
    os.environ["COLUMNS"] = str(HELP_WIDTH)  # argparse reads the terminal width from here
    sys.path.insert(0, str(ROOT))
    from apollo_blender_core.cli import build_parser

    parser = build_parser()
    python = f"{sys.version_info.major}.{sys.version_info.minor}"
    parts = [HEADER.format(python=python), "## apollo-blender\n", "```text\n" + parser.format_help() + "```\n"]
    for name, child in _subcommands(parser):
        parts += [f"## apollo-blender {name}\n", "```text\n" + child.format_help() + "```\n"]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    return write_or_check(
        CLI_DOC, cli_reference,
        generator="gen_cli_docs.py", description=__doc__.splitlines()[0], argv=argv)


if __name__ == "__main__":
    sys.exit(main())
