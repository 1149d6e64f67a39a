"""Rendering on real bpy: Workbench/Cycles stills, PNG sequences and MP4, the subprocess engine probe, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from blender_images import image_pixels  # noqa: E402

from apollo_blender_core.blender import render  # noqa: E402
from apollo_blender_core.blender.primitives import BlenderCubeSet, BlenderSphereSet  # noqa: E402
from apollo_blender_core.blender.scene import add_ground_plane, frame_camera, set_world_color  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402


@pytest.fixture(autouse=True)
def small_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    cubes = BlenderCubeSet(1)
    spheres = BlenderSphereSet(1)
    for frame in (1, 2, 3):
        cubes.set_cube_at_frame([0.3 * frame, 0, 0.25], [0, 0, 0.3 * frame], [0.5, 0.5, 0.5], frame,
                                color=(0.1, 0.3, 0.9))
        spheres.set_sphere_at_frame([-0.5, 0.5, 0.3], frame, radius=0.3, color=(0.9, 0.4, 0.1))
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 3
    frame_camera(frame_range=(1, 3), resolution=(160, 120))
    add_ground_plane()
    set_world_color((1, 1, 1))


def assert_not_blank(path: Path, size: tuple[int, int]) -> None:
    pixels = image_pixels(path)
    assert pixels.shape[:2] == (size[1], size[0])
    rgb = pixels[..., :3]
    assert rgb.std() > 0.02, f"{path} is (nearly) one colour"
    # the blue cube and the orange sphere are both in the picture
    assert np.any(rgb[..., 2] > rgb[..., 0] + 0.15), "no blue pixels"
    assert np.any(rgb[..., 0] > rgb[..., 2] + 0.15), "no orange pixels"


def _workbench_or_skip() -> None:
    try:
        render.probe_engine("WORKBENCH")
    except RenderError as exc:
        pytest.skip(f"Workbench cannot render on this machine: {exc}")


def test_workbench_still(tmp_path: Path) -> None:
    _workbench_or_skip()
    out = render.render_still(tmp_path / "still", frame=2, resolution=(160, 120))
    assert out.name == "still.png"
    assert_not_blank(out, (160, 120))


def test_cycles_still_needs_no_gl(tmp_path: Path) -> None:
    out = render.render_still(tmp_path / "cycles.png", engine="cycles", resolution=(64, 48), samples=4, frame=1)
    assert_not_blank(out, (64, 48))
    assert bpy.context.scene.render.engine == "CYCLES"


def test_png_sequence_and_mp4(tmp_path: Path) -> None:
    _workbench_or_skip()
    frames = render.render_animation(f"{tmp_path / 'frames'}/", resolution=(64, 48))
    assert [p.name for p in frames] == ["0001.png", "0002.png", "0003.png"]
    first, last = image_pixels(frames[0]), image_pixels(frames[-1])
    assert np.abs(first - last).max() > 0.1, "the cube moves, so frames must differ"
    prefixed = render.render_animation(tmp_path / "shots" / "take_", frame_start=2, frame_end=3,
                                       resolution=(64, 48))
    assert [p.name for p in prefixed] == ["take_0002.png", "take_0003.png"]
    video = render.render_animation(tmp_path / "clip.mp4", resolution=(64, 48), fps=12)
    assert video == [tmp_path / "clip.mp4"] and video[0].stat().st_size > 1000
    assert bpy.context.scene.render.fps == 12


def test_probe_reports_a_failing_engine_in_a_subprocess() -> None:
    reason = render._run_probe("NOT_AN_ENGINE")
    assert reason is not None and "exit status" in reason
    saved = dict(render._probed)
    render._probed["EEVEE"] = "a test render failed (killed by signal 6: EGL missing)"
    try:
        with pytest.raises(RenderError, match=r"EEVEE render engine cannot run here.*engine='CYCLES'"):
            render.probe_engine("eevee")
    finally:
        render._probed.clear()
        render._probed.update(saved)
    render.probe_engine("cycles")  # Cycles needs no GL: never probed
    assert "CYCLES" not in render._probed


def test_render_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(RenderError, match="unknown render engine 'povray'"):
        render.render_still(tmp_path / "x.png", engine="povray")
    with pytest.raises(RenderError, match="resolution must be two positive integers"):
        render.render_still(tmp_path / "x.png", resolution=(0, 10), engine="cycles")
    with pytest.raises(RenderError, match="MP4 cannot hold transparency"):
        render.render_animation(tmp_path / "x.mp4", transparent=True)
    with pytest.raises(RenderError, match="even width and height"):
        render.render_animation(tmp_path / "x.mp4", resolution=(65, 48), engine="cycles")
    with pytest.raises(RenderError, match="frame_end"):
        render.render_animation(tmp_path / "seq/", frame_start=5, frame_end=2, engine="cycles")
    bpy.context.scene.camera = None
    with pytest.raises(RenderError, match="has no camera"):
        render.render_still(tmp_path / "x.png", engine="cycles")
