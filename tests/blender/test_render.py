"""Rendering on real bpy: Workbench/Cycles stills, PNG sequences and MP4, the subprocess engine probe, errors,
quality looks, per-frame progress with an estimate, and Blender's output filtered line by line."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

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


def test_progress_lines_and_an_estimate_after_the_first_frame(tmp_path: Path, capfd: Any) -> None:
    capfd.readouterr()
    frames = render.render_animation(f"{tmp_path / 'seq'}/", engine="cycles", samples=2, resolution=(32, 24),
                                     progress=True)
    out, err = capfd.readouterr()
    assert len(frames) == 3 and all(p.is_file() for p in frames)
    lines = err.splitlines()
    progress = [line for line in lines if line.startswith("frame ")]
    assert [re.sub(r"\(.*\)", "", line).strip() for line in progress] == ["frame 1/3", "frame 2/3", "frame 3/3"]
    assert all(re.fullmatch(r"frame \d/3 \(\d+\.\d s\)", line) for line in progress)
    estimate = [line for line in lines if line.startswith("estimate: ")]
    assert len(estimate) == 1
    assert re.fullmatch(r"estimate: ~\d+ (s|min) for 3 frames at 32x24 \(CYCLES, 2 samples\); Ctrl-C to stop",
                        estimate[0])
    assert lines.index(estimate[0]) == lines.index(progress[0]) + 1  # told once the first frame is timed
    assert "Saved:" not in out  # Blender's own per-frame line gives way to the progress line
    render.render_still(tmp_path / "one.png", engine="cycles", samples=1, resolution=(16, 16), frame=1)
    assert "frame " not in capfd.readouterr().err  # progress is asked for, never printed unasked


def test_filtered_output_drops_only_the_matching_lines(capfd: Any) -> None:
    capfd.readouterr()
    with render.filtered_output(2, render.EGL_VERSION_RETRY):
        os.write(2, b"EGL Error (0x3009): EGL_BAD_MATCH: Arguments are inconsistent\n")
        os.write(2, b"EGL Error (0x3003): EGL_BAD_ALLOC: a real problem\n")
        os.write(2, b"something else\n")
    err = capfd.readouterr().err
    assert err == "EGL Error (0x3003): EGL_BAD_ALLOC: a real problem\nsomething else\n"


def test_quality_looks_and_explicit_samples(tmp_path: Path) -> None:
    _workbench_or_skip()
    scene = render.configure_render(engine="workbench", resolution=(32, 24), quality="draft")
    assert scene.display.render_aa == "FXAA" and render.render_samples(scene) == 1
    render.configure_render(engine="workbench", resolution=(32, 24), quality="final")
    assert scene.display.render_aa == "16"
    render.configure_render(engine="workbench", resolution=(32, 24), quality="final", samples=5)
    assert scene.display.render_aa == "5"  # explicit samples win over the look's anti-aliasing
    render.configure_render(engine="cycles", resolution=(32, 24), quality="final")
    assert render.render_samples(scene) == render.DEFAULT_SAMPLES["CYCLES"]
    assert scene.view_settings.view_transform == "Standard"  # colours as given, in every engine
    with pytest.raises(RenderError, match="unknown quality 'best'"):
        render.configure_render(engine="cycles", quality="best")
