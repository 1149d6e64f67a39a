"""The README's figure script, run as a user runs it (from Blender's start-up scene), renders the picture it
promises: the UR5 in translucent blue on white, framed, and nothing of the start-up scene left."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from blender_images import image_pixels  # noqa: E402
from conftest import ROOT, shared_data  # noqa: E402
from support.doc_blocks import fenced_blocks  # noqa: E402


def test_the_readme_script_renders_the_blue_ur5_from_the_start_up_scene(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    robots = shared_data("urdd", "apollo-resources", "robots", "ur5").parent
    (block,) = [b for b in fenced_blocks(ROOT / "README.md") if b.language == "python" and "render_still" in b.code]
    monkeypatch.setenv("APOLLO_ROBOTS_DIR", str(robots))
    monkeypatch.chdir(tmp_path)
    bpy.ops.wm.read_factory_settings()  # the start-up file: a cube, a camera and a light
    assert {"Cube", "Camera", "Light"} <= {o.name for o in bpy.data.objects}
    exec(compile(block.code, "README.md", "exec"), {"__name__": "__readme__"})

    names = {o.name for o in bpy.data.objects}
    assert not names & {"Cube", "Light"}, names
    assert {o.get("apollo_robot") for o in bpy.data.objects} - {None} == {"ur5"}
    pixels = image_pixels(tmp_path / "ur5.png")
    assert pixels.shape[:2] == (400, 640)
    rgb = pixels[..., :3].astype(np.float64)
    background = np.all(rgb > 0.98, axis=-1)
    subject = rgb[~background]
    assert 0.05 < subject.shape[0] / background.size < 0.9  # framed, neither lost nor cropped
    rows, cols = np.nonzero(~background)
    assert np.ptp(rows) > 0.6 * 400 or np.ptp(cols) > 0.6 * 640  # the camera fits the robot
    # translucent blue over white: the robot's pixels are blue, not the grey of Blender's cube
    assert np.median(subject[:, 2] - subject[:, 0]) > 0.1
