"""tools/gen_live_panel_image.py: its recording layout sees the widgets the text listing of docs/live.md sees, and
it draws the panel (real draw code, theme colours, Blender's font) into a PNG whose size follows the layout's
rows, in a bpy process of its own (the GPU context it needs is started by a Workbench render)."""

from __future__ import annotations

import importlib.util
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

import test_live_panel  # noqa: E402

from apollo_blender_core.addon import live_panel  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "gen_live_panel_image.py"
registered = test_live_panel.registered  # the fixture: the registered add-on's settings


def load_tool() -> Any:
    spec = importlib.util.spec_from_file_location("gen_live_panel_image", TOOL)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_picture_shows_the_widgets_of_the_text_listing(registered: Any) -> None:
    tool = load_tool()
    widgets = [item.text for item in tool.record_panel(registered).items()]
    listed = [line.strip() for line in live_panel.layout_listing(registered)[1:] if line.strip() != "+ box"]
    assert len(widgets) == len(listed)
    for text, line in zip(widgets, listed, strict=True):  # "Domain ID: [0]", "[ Connect ]  (apollo.live_connect)"
        assert line.startswith((text, f"[ {text} ]")), (text, line)


def test_the_generator_writes_a_png_of_the_layouts_size(registered: Any, tmp_path: Path) -> None:
    tool = load_tool()
    output = tmp_path / "panel.png"
    result = subprocess.run([sys.executable, str(TOOL), "--scale", "1", "--state", "default", "--output", str(output)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    data = output.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    size = struct.unpack(">II", data[16:24])  # IHDR width, height
    panel = tool.record_panel(registered)
    assert size == tool.panel_size(panel)
    assert size[1] > tool.rows(panel) * tool.UNIT  # every row of the layout is in the picture
    image = bpy.data.images.load(str(output))
    try:
        pixels = np.empty(len(image.pixels), np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    rgb = np.round(pixels.reshape(size[1], size[0], 4)[::-1, :, :3] * 255)  # rows top down
    theme = bpy.context.preferences.themes[0].user_interface
    button = np.round(np.array(theme.wcol_tool.inner[:3]) * 255)
    text = np.round(np.array(theme.wcol_regular.text[:3]) * 255)
    assert (rgb == button).all(axis=2).sum() > 4 * 100 * 10  # the four buttons' fill
    top, left = tool.HEADER + tool.PANEL_PAD + tool.BOX_PAD, tool.PANEL_PAD + tool.BOX_PAD
    first_label = rgb[top:top + tool.UNIT, left:tool.WIDTH // 2]  # "Connection": text, no icon
    assert (np.abs(first_label - text).max(axis=2) < 40).sum() > 30
    assert len(np.unique(first_label.reshape(-1, 3), axis=0)) > 20  # smoothed edges
