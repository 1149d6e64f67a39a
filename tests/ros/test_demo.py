"""`apollo-blender demo` end to end: real ROS 2 processes on loopback, a real session, a real .blend and renders.

The pipeline runs once per module (a short recording at a low resolution); the tests then inspect what it wrote.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 wheels)")
pytest.importorskip("airo_models", reason="needs the demo robot package airo-models")

from conftest import ROS_ENV  # noqa: E402

from apollo_blender_ros.demo.command import DemoPaths  # noqa: E402

RUN_CLI = "import sys; from apollo_blender_core.cli import main; sys.exit(main())"


def _cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env.update(ROS_ENV)
    return subprocess.run([sys.executable, "-c", RUN_CLI, *args], capture_output=True, text=True, env=env,
                          timeout=timeout_s, check=False)


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[DemoPaths, subprocess.CompletedProcess[str]]:
    out = tmp_path_factory.mktemp("demo")
    result = _cli("demo", "--duration", "2", "-o", str(out), "--resolution", "320x180", "--fps", "5",
                  "--samples", "1", timeout_s=600.0)
    return DemoPaths(out), result


@pytest.fixture(scope="module")
def demo(demo_run: tuple[DemoPaths, subprocess.CompletedProcess[str]]) -> DemoPaths:
    paths, result = demo_run
    assert result.returncode == 0, f"demo failed:\n{result.stdout}\n{result.stderr}"
    return paths


def test_demo_reports_each_stage_and_where_the_files_are(
    demo_run: tuple[DemoPaths, subprocess.CompletedProcess[str]], demo: DemoPaths
) -> None:
    stdout = demo_run[1].stdout
    for stage in range(1, 6):
        assert f"[{stage}/5]" in stdout, stdout
    for path in (demo.session, demo.scene, demo.preview, demo.video):
        assert str(path) in stdout
    assert "Next, try:" in stdout and "apollo-blender info" in stdout
    # the demo reserves a ROS domain of its own, even when started from an isolated parent (this test)
    assert "on loopback only" in stdout and f"ROS domain {ROS_ENV['ROS_DOMAIN_ID']} " not in stdout
    assert any((demo.logs / "ros").iterdir()), "the demo's ROS logs belong in its logs folder"


def test_session_is_summarised_by_info(demo: DemoPaths) -> None:
    result = _cli("info", str(demo.session))
    assert result.returncode == 0, result.stderr
    for expected in ("/joint_states", "/robot_description", "/visualization_marker_array", "ur5e"):
        assert expected in result.stdout, result.stdout


def test_robot_moves_in_the_scene(demo: DemoPaths) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(demo.scene))
    try:
        scene = bpy.context.scene
        tools = [o for o in bpy.data.objects if o.get("apollo_link") in ("tool0", "wrist_3_link")]
        assert tools, "no link object of the UR5e's wrist in the scene (custom property apollo_link)"
        assert scene.frame_end - scene.frame_start >= 10
        # the scene renders in Blender as preview.png was rendered (Workbench at the demo's resolution)
        render = scene.render
        assert (render.engine, render.resolution_x, render.resolution_y) == ("BLENDER_WORKBENCH", 320, 180)
        scene.frame_set(scene.frame_start)
        start = np.array(tools[0].matrix_world)
        scene.frame_set((scene.frame_start + scene.frame_end) // 2)
        middle = np.array(tools[0].matrix_world)
        moved_m = np.linalg.norm(middle[:3, 3] - start[:3, 3])
        assert moved_m > 0.02, f"the wrist moved only {moved_m:.4f} m between the first and the middle frame"
        markers = [o for o in bpy.data.objects if "markers/" in "/".join(c.name for c in o.users_collection)]
        assert markers, "the demo's markers are not in the scene"
    finally:
        bpy.ops.wm.read_factory_settings(use_empty=True)


def test_preview_is_not_blank(demo: DemoPaths) -> None:
    image = bpy.data.images.load(str(demo.preview))
    try:
        width, height = image.size
        assert (width, height) == (320, 180)
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        rgb = pixels.reshape(-1, 4)[:, :3]
        assert rgb.std(axis=0).max() > 0.05, "the preview is (nearly) one flat colour"
        assert len(np.unique(np.round(rgb, 2), axis=0)) > 50
    finally:
        bpy.data.images.remove(image)


def test_video_is_a_real_mp4(demo: DemoPaths) -> None:
    data = demo.video.read_bytes()
    assert data[4:8] == b"ftyp", "not an MP4 (ISO base media) file"
    assert b"moov" in data and b"mdat" in data
    clip = bpy.data.movieclips.load(str(demo.video))  # Blender's own FFmpeg decodes it
    try:
        assert tuple(clip.size) == (160, 90)  # half the preview, as the demo documents
        assert clip.frame_duration >= 10, f"only {clip.frame_duration} frames"
    finally:
        bpy.data.movieclips.remove(clip)
