"""A URDD we build loads in the original ``apollo-toolbox-py`` 0.0.13, and its FK agrees with ours.

The toolbox needs numpy 2, so it lives in its own venv (``make .venv-apollo/.stamp``, exported as
``APOLLO_TOOLBOX_PYTHON``); this test talks to it through a subprocess running ``tests/tools/apollo_toolbox_fk.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from conftest import shared_data

from apollo_blender_core.urdd import ResourcesRootDirectory, build_urdd
from apollo_blender_core.urdd.robots import load_robot

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "tools" / "apollo_toolbox_fk.py"


def _toolbox_python() -> Path:
    python = Path(os.environ.get("APOLLO_TOOLBOX_PYTHON") or ROOT / ".venv-apollo" / "bin" / "python")
    if not python.is_file():
        pytest.skip(f"needs the apollo-toolbox-py venv at {python} (make .venv-apollo/.stamp builds it)")
    probe = subprocess.run([str(python), "-c", "import apollo_toolbox_py"], capture_output=True, timeout=60)
    if probe.returncode != 0:
        pytest.skip(f"{python} has no apollo_toolbox_py: {probe.stderr.decode()[-300:]}")
    return python


def _toolbox_fk(root: Path, name: str, states: np.ndarray) -> dict[str, Any]:
    result = subprocess.run(
        [str(_toolbox_python()), str(SCRIPT), str(root), name, json.dumps(states.tolist())],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=root,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    data: dict[str, Any] = json.loads(result.stdout)
    return data


def test_ur5_urdd_loads_in_apollo_toolbox_and_fk_agrees(tmp_path: Path) -> None:
    urdf = shared_data("urdf", "ur5", "ur_description", "urdf", "ur5.urdf")
    _toolbox_python()
    report = build_urdd(urdf, tmp_path, name="ur5", decomposition=False, progress=False)
    ours = ResourcesRootDirectory(tmp_path).get_subdirectory("ur5").to_chain_numpy()
    states = np.random.default_rng(11).uniform(-3.0, 3.0, (4, ours.num_dofs))
    theirs = _toolbox_fk(tmp_path, "ur5", states)
    assert theirs["num_dofs"] == ours.num_dofs == 6
    assert tuple(theirs["link_names"]) == ours.link_names
    np.testing.assert_allclose(np.array(theirs["poses"]), ours.fk(states), atol=1e-9)
    # and both agree with the source URDF
    np.testing.assert_allclose(ours.fk(states), load_robot(urdf).fk(ours.robot_q(states)), atol=1e-12)
    # the toolbox finds every mesh file the modules list, through its own path recovery
    assert theirs["mesh_files"]["plain_glb"] == theirs["mesh_files"]["plain_obj"] == report.plain_links == 7
    assert theirs["mesh_files"]["convex_hull_obj"] == report.hull_links == 7
    assert theirs["mesh_files"]["original"] == 7


def test_decomposition_module_paths_resolve_in_apollo_toolbox(tmp_path: Path) -> None:
    pytest.importorskip("vhacdx", reason="convex decomposition needs the vhacdx package")
    _toolbox_python()
    source = tmp_path / "src"
    source.mkdir()
    a = trimesh.creation.box(extents=(0.3, 0.1, 0.1))
    a.apply_translation((0.15, 0.0, 0.0))
    b = trimesh.creation.box(extents=(0.1, 0.1, 0.3))
    b.apply_translation((0.0, 0.0, 0.15))
    trimesh.util.concatenate([a, b]).export(source / "ell.stl")
    (source / "ell.urdf").write_text(
        '<robot name="ell"><link name="a"><visual><geometry><mesh filename="ell.stl"/></geometry></visual></link>'
        '<link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    root = tmp_path / "robots"
    report = build_urdd(source / "ell.urdf", root, progress=False, cache_dir=None, jobs=1)
    theirs = _toolbox_fk(root, "ell", np.array([[0.3]]))
    assert theirs["mesh_files"]["convex_decomposition_obj"] == report.decomposition_pieces >= 2
