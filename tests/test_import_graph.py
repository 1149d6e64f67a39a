"""The import-graph checks of tests/test_isolation.py catch each kind of bad import (on small trees in tmp_path)."""

from __future__ import annotations

from pathlib import Path

import pytest
from support.import_graph import ImportGraph, import_cycles, layer_violations, package_cycles

# a tree that keeps every rule: lazy tables, relative imports, bpy only in the Blender layer, rclpy on the ROS side
CLEAN_TREE = {
    "apollo_blender_core/__init__.py": '"""Core."""\n_LAZY = {"Robot": "apollo_blender_core.model.robot"}\n',
    "apollo_blender_core/errors.py": "class ApolloBlenderError(Exception):\n    pass\n",
    "apollo_blender_core/model/__init__.py": "",
    "apollo_blender_core/model/robot.py": "from ..errors import ApolloBlenderError\n",
    "apollo_blender_core/session/__init__.py": '_LAZY = {"read": "apollo_blender_core.session.reader"}\n',
    "apollo_blender_core/session/reader.py": "from apollo_blender_core.model import robot\n",
    "apollo_blender_core/blender/__init__.py": '_LAZY = {"ChainBlender": "robot_objects"}\n',
    "apollo_blender_core/blender/robot_objects.py": "import bpy\n\nfrom apollo_blender_core.model.robot import Robot\n",
    "apollo_blender_core/prelude_bpy.py": "import mathutils\n",
    "apollo_blender_ros/__init__.py": "",
    "apollo_blender_ros/recorder.py": "import rclpy\n\nfrom apollo_blender_core.session import reader\n",
}


def _graph(tmp_path: Path, **changes: str) -> ImportGraph:
    """The graph of CLEAN_TREE with ``changes`` (dotted module name -> source appended to it) written out."""
    files = dict(CLEAN_TREE)
    for module, source in changes.items():
        name = module.replace(".", "/")
        path = next(p for p in (f"{name}.py", f"{name}/__init__.py") if p in files)
        files[path] += source
    for relative, text in files.items():
        (tmp_path / relative).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / relative).write_text(text, encoding="utf-8")
    return ImportGraph(tmp_path)


def test_the_clean_tree_passes(tmp_path: Path) -> None:
    graph = _graph(tmp_path)
    assert layer_violations(graph) == []
    assert import_cycles(graph) == []
    assert package_cycles(graph) == []
    edges = graph.edges()
    # the tables count as imports, relative names included; a package above the importer does not
    assert "apollo_blender_core.model.robot" in edges["apollo_blender_core"]
    assert "apollo_blender_core.blender.robot_objects" in edges["apollo_blender_core.blender"]
    assert "apollo_blender_core.errors" in edges["apollo_blender_core.model.robot"]
    assert "apollo_blender_core" not in edges["apollo_blender_core.model.robot"]
    # importing a.b.c from outside a.b runs a.b too
    assert {"apollo_blender_core.session", "apollo_blender_core.session.reader"} <= set(
        edges["apollo_blender_ros.recorder"])


@pytest.mark.parametrize("module", ["bpy", "mathutils", "rclpy", "bpy.types"])
def test_a_pure_module_importing_an_outside_module_lazily_fails(tmp_path: Path, module: str) -> None:
    graph = _graph(tmp_path, **{"apollo_blender_core.model.robot": f"\n\ndef f():\n    import {module}\n"})
    problems = layer_violations(graph)
    assert len(problems) == 1
    assert f"robot.py:5: apollo_blender_core.model.robot imports {module}" in problems[0]


def test_importing_bpy_through_import_module_or_from_fails(tmp_path: Path) -> None:
    source = "\nimport importlib\nimportlib.import_module('bpy')\nfrom mathutils import Matrix\n"
    problems = layer_violations(_graph(tmp_path, **{"apollo_blender_core.session.reader": source}))
    assert [p.split(": ", 1)[1].split(" (")[0] for p in problems] == [
        "apollo_blender_core.session.reader imports bpy", "apollo_blender_core.session.reader imports mathutils"]


def test_the_core_importing_the_ros_side_fails(tmp_path: Path) -> None:
    source = "\n\ndef f():\n    from apollo_blender_ros import recorder\n"
    problems = layer_violations(_graph(tmp_path, **{"apollo_blender_core.model.robot": source}))
    assert any("imports apollo_blender_ros.recorder (the core never imports apollo_blender_ros)" in p
               for p in problems)


def test_the_core_naming_the_ros_side_in_a_lazy_table_fails(tmp_path: Path) -> None:
    source = '_MORE = {"Recorder": "apollo_blender_ros.recorder"}\n'
    problems = layer_violations(_graph(tmp_path, **{"apollo_blender_core": source}))
    assert any("apollo_blender_core imports apollo_blender_ros.recorder" in p for p in problems)


@pytest.mark.parametrize("source", [
    "from apollo_blender_core.session.reader import read\n",
    "from apollo_blender_core import session\n",
    "\n\ndef f():\n    import apollo_blender_core.session\n",
])
def test_the_blender_layer_importing_the_session_package_fails(tmp_path: Path, source: str) -> None:
    problems = layer_violations(_graph(tmp_path, **{"apollo_blender_core.blender.robot_objects": source}))
    assert problems and all("(the Blender layer never imports apollo_blender_core.session)" in p for p in problems)


def test_a_layer_importing_a_later_layer_fails(tmp_path: Path) -> None:
    source = "\n\ndef f():\n    from apollo_blender_core.session.reader import read\n"
    problems = layer_violations(_graph(tmp_path, **{"apollo_blender_core.model.robot": source}))
    assert len(problems) == 1  # one line for the statement, though it runs the package and its reader
    assert "apollo_blender_core.model.robot imports apollo_blender_core.session" in problems[0]
    assert "each imports only those before it" in problems[0]


def test_a_pure_module_importing_the_blender_layer_eagerly_fails(tmp_path: Path) -> None:
    lazy = "\n\ndef f():\n    from apollo_blender_core.blender.robot_objects import ChainBlender\n"
    assert layer_violations(_graph(tmp_path, **{"apollo_blender_core": lazy})) == []
    problems = layer_violations(_graph(tmp_path, **{"apollo_blender_core": "import apollo_blender_core.prelude_bpy\n"}))
    assert len(problems) == 1 and "bpy loads with it" in problems[0]


def test_type_checking_imports_are_not_eager(tmp_path: Path) -> None:
    source = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
              "    from apollo_blender_core.blender import robot_objects\n")
    graph = _graph(tmp_path, **{"apollo_blender_core": source})
    (imp,) = [i for i in graph.imports if i.target == "apollo_blender_core.blender.robot_objects"
              and i.importer == "apollo_blender_core" and i.line == 5]
    assert not imp.eager
    assert layer_violations(graph) == []


def test_a_two_module_cycle_through_a_lazy_import_fails(tmp_path: Path) -> None:
    source = "\n\ndef f():\n    from apollo_blender_core.model.robot import Robot\n"
    cycles = import_cycles(_graph(tmp_path, **{"apollo_blender_core.errors": source}))
    assert cycles == [
        "2 modules in a cycle ['apollo_blender_core.errors', 'apollo_blender_core.model.robot']; e.g. "
        "apollo_blender_core.errors -> apollo_blender_core.model.robot -> apollo_blender_core.errors "
        "(apollo_blender_core/errors.py:6, apollo_blender_core/model/robot.py:1)"]


def test_a_cycle_through_a_lazy_table_and_a_package_fails(tmp_path: Path) -> None:
    # session/__init__ names the reader in its table; a module the reader imports goes back to the package
    source = "\n\ndef f():\n    from apollo_blender_core.session import read\n"
    cycles = import_cycles(_graph(tmp_path, **{"apollo_blender_core.model.robot": source}))
    assert len(cycles) == 1
    for module in ("model.robot", "session'", "session.reader"):
        assert f"apollo_blender_core.{module}" in cycles[0]


def test_a_package_cycle_without_a_module_cycle_fails(tmp_path: Path) -> None:
    # blender.other -> a facade module -> blender.robot_objects: no module imports itself back, but the packages circle
    _graph(tmp_path)
    (tmp_path / "apollo_blender_core/facade.py").write_text("from apollo_blender_core.blender import robot_objects\n")
    lazy = "\n\ndef f():\n    import apollo_blender_core.facade\n"
    (tmp_path / "apollo_blender_core/blender/other.py").write_text(lazy)
    graph = ImportGraph(tmp_path)
    assert import_cycles(graph) == []
    (cycle,) = package_cycles(graph)
    assert cycle.startswith("2 packages in a cycle ['apollo_blender_core.blender', 'apollo_blender_core.facade']")
    assert "other.py:4: apollo_blender_core.blender.other imports apollo_blender_core.facade" in cycle
    assert "facade.py:1: apollo_blender_core.facade imports apollo_blender_core.blender" in cycle
