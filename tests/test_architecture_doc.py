"""docs/architecture.md matches the tree: its module map is the generated one, and every module, name and path it
mentions exists (read from the source: nothing is imported)."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "architecture.md"
GENERATOR = ROOT / "tools" / "gen_architecture_doc.py"
PACKAGES = ("apollo_blender_core", "apollo_blender_ros")
DOTTED = re.compile(r"\bapollo_blender_(?:core|ros)(?:\.\w+)+")
SLASHED = re.compile(r"\bapollo_blender_(?:core|ros)(?:/[\w.]+)+/?")

sys.path.insert(0, str(ROOT / "tools"))
import gen_architecture_doc  # noqa: E402


def _source_file(module: str) -> Path | None:
    base = ROOT.joinpath(*module.split("."))
    return next((p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file()), None)


def _top_level_names(path: Path) -> set[str]:
    """What ``from module import name`` finds: definitions, assignments, imports and ``_LAZY`` keys."""
    names = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
            if any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in targets) and isinstance(node.value, ast.Dict):
                names.update(k.value for k in node.value.keys if isinstance(k, ast.Constant))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def _missing(dotted: str) -> str | None:
    """None when ``dotted`` is a module, or a module followed by a name it defines."""
    parts = dotted.split(".")
    for end in range(len(parts), 0, -1):
        path = _source_file(".".join(parts[:end]))
        if path is not None:
            if end == len(parts) or parts[end] in _top_level_names(path):
                return None
            return f"{'.'.join(parts[:end])} defines no {parts[end]!r}"
    return "no such module"


def test_module_map_matches_the_tree() -> None:
    result = subprocess.run([sys.executable, str(GENERATOR), "--check"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_module_map_has_a_row_per_module() -> None:
    rows = gen_architecture_doc.module_map()
    files = sorted(p.relative_to(ROOT).as_posix() for package in PACKAGES for p in (ROOT / package).rglob("*.py"))
    assert len(files) > 50
    for relative in files:
        shown = relative.removesuffix("__init__.py")
        assert f"| `{shown}` | " in rows, f"{relative} has no row"


def test_summary_is_the_docstrings_first_sentence(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text('"""The :class:`~a.b.Thing` and ``x | y``: a table.\n\nNot this. Nor this."""\n')
    assert gen_architecture_doc.summary(module) == "The `Thing` and `x \\| y`: a table."
    module.write_text('"""First sentence, wrapped\nover two lines. Second sentence."""\n')
    assert gen_architecture_doc.summary(module) == "First sentence, wrapped over two lines."


def test_names_and_paths_on_the_page_exist() -> None:
    text = PAGE.read_text(encoding="utf-8")
    problems = [f"{name}: {why}" for name in sorted(set(DOTTED.findall(text))) if (why := _missing(name))]
    problems += [f"{path}: no such file" for path in sorted(set(SLASHED.findall(text))) if not (ROOT / path).exists()]
    assert not problems, "docs/architecture.md names what the tree lacks:\n" + "\n".join(problems)


def test_a_missing_name_is_caught() -> None:
    assert _missing("apollo_blender_core.session.reader.read_session") is None
    assert _missing("apollo_blender_core.load_robot") is None  # a lazy export
    assert _missing("apollo_blender_core.session.reader.no_such_name") is not None
    assert _missing("apollo_blender_core.no_such_module") is not None
