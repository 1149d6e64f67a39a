"""Names a package exports but imports on first use, so that importing the package stays fast.

A package lists its names twice, in one shape: ``from module import name`` under ``if TYPE_CHECKING:`` (so mypy
and readers see the real objects and their types) and ``name -> module`` in its ``_LAZY`` table (what runs);
``tests/test_entry_points.py`` checks that the two agree and that ``__all__`` names them all.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_getattr(package: str, table: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package`` for the names in ``table`` (name -> module,
    absolute or relative to ``package``): the first access imports the module and keeps the value in the package.

    Raises (from ``__getattr__``):
        AttributeError: a name that is not in ``table``.
    """
    namespace = importlib.import_module(package).__dict__

    def get(name: str) -> Any:
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module if "." in module else f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def names() -> list[str]:
        return sorted(set(namespace) | set(table))

    return get, names
