"""Render times of one figure (the UR5 at 1 rad, or a primitives scene without the shared data) per engine.

Baseline: Workbench with FXAA (one pass), the cheapest render Blender offers; the other rows are ratios to it.
Run: ``.venv/bin/python bench/render.py [--quick] [--eevee]`` (EEVEE on software GL compiles shaders for a minute).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

from apollo_blender_core.blender.primitives import BlenderCubeSet, BlenderLineSet
from apollo_blender_core.blender.render import probe_engine, render_still
from apollo_blender_core.blender.scene import add_ground_plane, add_lighting, clear_scene, frame_camera, set_world_color

SHARED_UR5 = Path(__file__).resolve().parents[2] / "shared" / "data" / "urdf" / "ur5" / "ur_description"


def build_scene() -> str:
    clear_scene()
    if (SHARED_UR5 / "urdf" / "ur5.urdf").is_file():
        from apollo_blender_core.blender.robot_objects import ChainBlender
        from apollo_blender_core.urdd.robots import load_robot

        robot = load_robot(SHARED_UR5 / "urdf" / "ur5.urdf", package_paths={"ur_description": SHARED_UR5})
        ChainBlender.spawn(robot).set_state(np.ones(robot.num_dofs))
        subject = "UR5 (66k triangles)"
    else:
        lines, cubes = BlenderLineSet(50), BlenderCubeSet(50)
        rng = np.random.default_rng(0)
        for _ in range(50):
            lines.set_line_at_frame(rng.normal(size=3), rng.normal(size=3), 1, radius=0.02)
            cubes.set_cube_at_frame(rng.normal(size=3), rng.normal(size=3), [0.2, 0.2, 0.2], 1)
        bpy.context.scene.frame_set(1)
        subject = "50 lines + 50 cubes"
    frame_camera(resolution=(640, 400))
    add_ground_plane(z=None)
    add_lighting("studio")
    set_world_color((1, 1, 1))
    return subject


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="320x200 instead of 640x400")
    parser.add_argument("--eevee", action="store_true", help="also time EEVEE (slow on software GL)")
    args = parser.parse_args()
    resolution = (320, 200) if args.quick else (640, 400)
    subject = build_scene()
    t0 = time.perf_counter()
    probe_engine("WORKBENCH")
    probe_s = time.perf_counter() - t0
    runs = [("workbench FXAA (baseline)", "WORKBENCH", 1), ("workbench AA 8 (default)", "WORKBENCH", 8),
            ("cycles 16 samples", "CYCLES", 16)]
    if args.eevee:
        runs.append(("eevee 16 samples", "EEVEE", 16))
    print(f"{subject}, {resolution[0]}x{resolution[1]}; Workbench GL probe (subprocess, once): {probe_s:.1f} s")
    print(f"{'engine':<28} {'seconds':>8} {'vs baseline':>12}")
    baseline = None
    with tempfile.TemporaryDirectory() as tmp:
        for label, engine, samples in runs:
            t0 = time.perf_counter()
            render_still(Path(tmp) / f"{engine}.png", engine=engine, resolution=resolution, samples=samples)
            seconds = time.perf_counter() - t0
            baseline = baseline or seconds
            print(f"{label:<28} {seconds:8.2f} {seconds / baseline:11.1f}x", flush=True)


if __name__ == "__main__":
    main()
