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
