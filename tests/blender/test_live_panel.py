"""The add-on's ROS 2 panel in a bpy process: it registers (with or without rclpy), its layout is what
docs/live.md lists, and its Connect / Record / Stop operators, called through bpy.ops, drive the real engine
against a publisher process on the isolated loopback domain."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from apollo_blender_core import addon  # noqa: E402
from apollo_blender_core.addon import live_panel  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
TIMEOUT_S = 120.0


@pytest.fixture
def registered() -> Iterator[Any]:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        yield bpy.context.scene.apollo_live
    finally:
        addon.unregister()


def test_the_panel_and_operators_register_and_the_docs_list_the_real_layout(registered: Any) -> None:
    assert bpy.types.APOLLO_PT_live.bl_category == "ROS 2" and bpy.types.APOLLO_PT_live.bl_space_type == "VIEW_3D"
    for name in ("live_connect", "live_disconnect", "live_record", "live_stop"):
        assert hasattr(bpy.ops.apollo, name)
    assert registered.discovery_range == "localhost"
    listing = live_panel.layout_listing(registered)
    assert "    [ Connect ]  (apollo.live_connect)" in listing and "    Discovery: [localhost]" in listing
    assert "\n".join(listing) in (ROOT / "docs" / "live.md").read_text(encoding="utf-8")


def test_a_bad_style_file_stops_connect_with_its_error_line(registered: Any, tmp_path: Path) -> None:
    style = tmp_path / "style.yaml"
    style.write_text("/scan: {color_map: jet}\n", encoding="utf-8")
    registered.style = str(style)
    with pytest.raises(RuntimeError, match=r"style file .*style.yaml: /scan: color_map: 'jet' is not a colour map"):
        bpy.ops.apollo.live_connect()
    assert live_panel.session.engine is None and "color_map" in live_panel.session.error
    live_panel.session.error = ""


def test_without_rclpy_the_add_on_registers_and_the_panel_says_how_to_install(tmp_path: Path) -> None:
    script = f"""
import sys
sys.modules["rclpy"] = None
import bpy
from apollo_blender_core import addon
from apollo_blender_core.addon import live_panel
addon.register()
bpy.context.scene.apollo_live.ros_python_path = {str(tmp_path)!r}
try:
    bpy.ops.apollo.live_connect()
except RuntimeError as exc:
    print("refused:", exc)
print("path added:", {str(tmp_path)!r} in sys.path)
print("\\n".join(live_panel.layout_listing(bpy.context.scene.apollo_live)))
addon.unregister()
"""
    result = subprocess.run([PY, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "refused:" in result.stdout and "path added: True" in result.stdout
    assert "rclpy not found" in result.stdout and "(ERROR)" in result.stdout  # the panel's own words
    assert "not connected" in result.stdout


def test_connect_record_and_stop_drive_the_engine(registered: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  ros_env: dict[str, str]) -> None:
    pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
    from mcap.reader import make_reader

    from apollo_blender_ros.testing.live_traffic import write_robot

    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    urdf, package, package_dir = write_robot(tmp_path)
    registered.domain_id = int(ros_env["ROS_DOMAIN_ID"])
    registered.package_paths = f"{package}={package_dir}"
    registered.record_path = str(tmp_path / "panel.mcap")
    go, log = tmp_path / "go", tmp_path / "traffic.log"
    with log.open("wb") as out:
        traffic = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.live_traffic", "--description", str(urdf),
                                    "--duration", "2", "--joint-rate", "500", "--marker-array-rate", "30",
                                    "--go-file", str(go), "--match-timeout", str(TIMEOUT_S)],
                                   env={**os.environ, **ros_env}, stdout=out, stderr=subprocess.STDOUT)
        try:
            assert bpy.ops.apollo.live_connect() == {"FINISHED"}
            engine = live_panel.session.engine
            assert engine is not None and engine.connected
            assert bpy.ops.apollo.live_record() == {"FINISHED"} and engine.recording == tmp_path / "panel.mcap"

            def tick_until(done: Any, what: str) -> None:
                deadline = time.monotonic() + TIMEOUT_S
                while not done():
                    assert time.monotonic() < deadline, f"timed out waiting for {what}: {log.read_text()[-2000:]}"
                    assert live_panel.tick() is not None, live_panel.session.error
                    time.sleep(1 / 60)

            tick_until(lambda: len([t for t in engine.topics() if t.publishers]) == 3, "the publishers")
            go.touch()
            tick_until(lambda: '"sent"' in log.read_text(), "the publisher")
            sent = json.loads(log.read_text().splitlines()[-1])["sent"]
            tick_until(lambda: sum(t.received for t in engine.topics()) == sum(sent.values()), "every message")
            assert live_panel.session.view.robot is not None  # the live robot is in the scene
            assert bpy.ops.apollo.live_stop() == {"FINISHED"} and engine.recording is None
        finally:
            traffic.wait(60)
    with (tmp_path / "panel.mcap").open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == sent
    replayed = bpy.data.collections["replay"]  # Stop keyed the recording into the scene
    scene = bpy.context.scene
    assert scene.frame_end - scene.frame_start > 30
    assert any(obj.animation_data is not None and obj.animation_data.action is not None
               for obj in replayed.all_objects)
    assert bpy.ops.apollo.live_disconnect() == {"FINISHED"} and live_panel.session.engine is None
