"""`apollo-blender` subcommands: replay (to be filled in by its owner)."""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add this module's subcommands to ``subparsers``."""
