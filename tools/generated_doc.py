"""The command line shared by the generators of docs pages (``tools/gen_*.py``): write the page, or ``--check``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


def write_or_check(page: Path, render: Callable[[], str], *, generator: str, description: str,
                   argv: list[str] | None = None) -> int:
    """Write ``render()`` to ``page``; with ``--check`` write nothing and exit 1 when the page is out of date."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--check", action="store_true", help=f"exit 1 if {page.name} is out of date, write nothing")
    options = parser.parse_args(argv)
    text = render()
    if options.check:
        current = page.read_text(encoding="utf-8") if page.exists() else ""
        if current != text:
            print(f"{page} is out of date: run .venv/bin/python tools/{generator}", file=sys.stderr)
            return 1
        return 0
    page.write_text(text, encoding="utf-8")
    print(f"wrote {page}")
    return 0
