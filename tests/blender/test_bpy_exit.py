"""A script using the Blender layer exits by itself, with its output piped (as under subprocess or CI).

bpy 4.5 never finishes its teardown while a Python handler is still registered and stdout is not a terminal; the
primitives' flush handlers are installed on first use and taken out at exit. The scripts run on the bpy of this
interpreter (``.venv-bpy45/bin/python -m pytest`` runs them on 4.5).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from support.robots import JOINT_ZOO_URDF

pytest.importorskip("bpy", reason="needs Blender's bpy module")

EXIT_TIMEOUT_S = 60

SCRIPT = """
import sys
from apollo_blender_core.prelude_bpy import *

urdf, blend, mode = sys.argv[1:4]
if mode != "import only":
    robot = ChainBlender.spawn(urdf)
    states = [[0.01 * k] * robot.robot.num_dofs for k in range(20)]
    robot.keyframe_discrete_trajectory(states)
    lines = BlenderLineSet(2)
    cubes = BlenderCubeSet(2)
    for frame in range(1, 6):
        lines.set_line_at_frame([0, 0, 0], [1, 0, 0.1 * frame], frame)
        cubes.set_cube_at_frame([0, 0, 0.1 * frame], [0, 0, 0], [0.1, 0.1, 0.1], frame)
    if mode == "save":
        save_blend(blend)
print("script done", mode)
"""


@pytest.mark.parametrize("mode", ["import only", "save", "queued calls left at exit"])
def test_a_piped_script_exits_by_itself(tmp_path: Path, mode: str) -> None:
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(JOINT_ZOO_URDF)
    blend = tmp_path / "scene.blend"
    try:
        run = subprocess.run([sys.executable, "-c", SCRIPT, str(urdf), str(blend), mode], capture_output=True,
                             text=True, timeout=EXIT_TIMEOUT_S, stdin=subprocess.DEVNULL, cwd=tmp_path)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the script ({mode}) did not exit within {EXIT_TIMEOUT_S} s; its output: {exc.stdout!r}")
    assert run.returncode == 0, run.stderr
    assert f"script done {mode}" in run.stdout
    assert blend.exists() == (mode == "save")
