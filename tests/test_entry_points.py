"""The public entry points are typed and explicit: mypy sees a real type (never ``Any``) for every public name and
its members, the lazy packages name the same objects for mypy and at run time, and importing the package stays
light (no numpy, rosbags or bpy until a name is used)."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import re
import subprocess
import sys
import typing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAZY_PACKAGES = ("apollo_blender_core", "apollo_blender_core.session", "apollo_blender_core.blender")
# every name of their __all__ is public API
ENTRY_MODULES = ("apollo_blender_core", "apollo_blender_core.session", "apollo_blender_core.prelude",
                 "apollo_blender_core.replay", "apollo_blender_core.planning.inputs")
# what planning accepts and gives, beyond the entry modules
PLANNING_NAMES = {
    "apollo_blender_core.planning.replay_plan": ("plan_replay", "replay_span", "resample_positions", "ReplayPlan",
                                            "RobotMotion", "lookup_many_or_nan"),
    "apollo_blender_core.planning.scene_plan": ("plan_scene", "ScenePlan", "check_display_topics"),
    "apollo_blender_core.planning.replay_robots": ("robots_for_replay", "RobotSource"),
    "apollo_blender_core.planning.marker_stream": ("read_session_for_replay",),
    "apollo_blender_core.planning.figure.plan": ("plan_figure", "figure_span", "figure_instants", "Instants"),
    "apollo_blender_core.planning.figure.model": ("Ghost", "FigureCamera", "Panel", "LegendBar", "PageLayout"),
    "apollo_blender_core.planning.markers": ("build_marker_timeline", "MarkerTimelineBuilder", "MarkerEventLike",
                                             "MarkerLike"),
}
# members whose Any is known and left for now, each with the reason
KNOWN_ANY = {
    "DisplayMessages": "the decoded messages of one topic are of several types (point clouds, scans, maps, ...)",
}
# numpy's own Any: the shape parameter of ndarray and the scalar types inside ArrayLike
NUMPY_ANY = re.compile(r"(numpy[\w.]*\[)Any\b")


def _source(module: str) -> Path:
    base = ROOT.joinpath(*module.split("."))
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def _type_checking_imports(tree: ast.Module, package: str) -> dict[str, str]:
    """name -> absolute module of every ``from module import name`` under ``if TYPE_CHECKING:``."""
    names = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for statement in node.body:
                assert isinstance(statement, ast.ImportFrom) and statement.module, ast.unparse(statement)
                names.update((alias.name, statement.module) for alias in statement.names)
    return names


def _assigned(tree: ast.Module, target: str) -> object:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == target for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"no literal {target} at the top level")


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_lazy_tables_name_what_the_type_checking_imports_name(package: str) -> None:
    tree = ast.parse(_source(package).read_text(encoding="utf-8"))
    table = _assigned(tree, "_LAZY")
    assert isinstance(table, dict)
    absolute = {name: module if "." in module else f"{package}.{module}" for name, module in table.items()}
    assert absolute == _type_checking_imports(tree, package)
    eager = {alias.asname or alias.name for node in tree.body if isinstance(node, ast.ImportFrom)
             and node.module not in ("__future__", "typing") for alias in node.names}
    exported = _assigned(tree, "__all__")
    assert isinstance(exported, list) and len(exported) == len(set(exported))
    assert set(exported) == set(table) | eager


@pytest.mark.parametrize("package", [p for p in LAZY_PACKAGES if p != "apollo_blender_core.blender"])
def test_every_exported_name_resolves_and_unknown_names_fail(package: str) -> None:
    module = importlib.import_module(package)
    for name in module.__all__:
        assert getattr(module, name) is not None, name
    assert set(module.__all__) <= set(dir(module))
    with pytest.raises(AttributeError, match="has no attribute 'Robto'"):
        module.Robto  # noqa: B018


def test_importing_the_package_loads_nothing_heavy() -> None:
    script = ("import sys, apollo_blender_core, apollo_blender_core.session, apollo_blender_core.blender; "
              "print(sorted(m for m in ('numpy', 'rosbags', 'bpy', 'rclpy', 'apollo_blender_core.model.robot') "
              "if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def _public_members(cls: type) -> list[str]:
    """The public attributes and methods of ``cls`` defined by this project (fields and annotations too)."""
    names: set[str] = set()
    for base in cls.__mro__:
        if base.__module__.startswith("apollo_blender_core"):
            names |= set(vars(base)) | set(getattr(base, "__annotations__", {}))
    if dataclasses.is_dataclass(cls):
        names |= {f.name for f in dataclasses.fields(cls)}
    return sorted(n for n in names if not n.startswith("_"))


def _reveal_snippet() -> tuple[str, list[str]]:
    """A module that reveals the type of every public name and of every public member of a public class; the
    labels say which line reveals what."""
    named = {m: tuple(importlib.import_module(m).__all__) for m in ENTRY_MODULES} | PLANNING_NAMES
    lines = [f"import {module}" for module in named]
    labels = [""] * len(lines)
    seen: set[object] = set()
    for module, names in named.items():
        for name in names:
            obj = getattr(importlib.import_module(module), name)
            lines.append(f"reveal_type({module}.{name})")
            labels.append(f"{module}.{name}")
            if not inspect.isclass(obj) or obj in seen or issubclass(obj, BaseException) or typing.is_typeddict(obj):
                continue
            seen.add(obj)
            lines.append(f"def _members_of_{len(seen)}(x: {module}.{name}) -> None:")
            labels.append("")
            for member in _public_members(obj):
                lines.append(f"    reveal_type(x.{member})")
                labels.append(f"{name}.{member}")
    return "\n".join(lines) + "\n", labels


def test_public_names_and_planning_inputs_have_no_any_type(tmp_path: Path) -> None:
    api = pytest.importorskip("mypy.api", reason="needs mypy (in .venv)")
    snippet, labels = _reveal_snippet()
    path = tmp_path / "reveal_public_api.py"
    path.write_text(snippet, encoding="utf-8")
    out, err, _ = api.run(["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(ROOT / ".mypy_cache"),
                           "--no-error-summary", str(path)])
    revealed: dict[str, str] = {}
    errors = []
    for line in out.splitlines():
        # mypy's cache replays an unchanged module's notes under the path it was first checked at
        match = re.match(rf"\S*{re.escape(path.name)}:(\d+): (\w+): (.*)", line)
        assert match, line
        label = labels[int(match.group(1)) - 1]
        if match.group(2) == "note" and match.group(3).startswith("Revealed type is "):
            revealed[label] = match.group(3).removeprefix("Revealed type is ")
        else:
            errors.append(f"{label}: {match.group(3)}")
    assert not errors and not err, "\n".join(errors) + err
    assert len(revealed) == sum(1 for label in labels if label) > 100  # everything was revealed
    with_any = {label: text for label, text in revealed.items()
                if re.search(r"\bAny\b", NUMPY_ANY.sub(r"\1_", text)) and not set(label.split(".")) & set(KNOWN_ANY)}
    assert not with_any, "public names typed Any:\n" + "\n".join(f"{k}: {v}" for k, v in sorted(with_any.items()))
    assert "def (path: str | os.PathLike[str]" in revealed["apollo_blender_core.read_session"]
    assert revealed["apollo_blender_core.prelude.read_session"] == revealed["apollo_blender_core.read_session"]
