"""Render farm throughput: frames per second of one and of two single-thread Dask workers on the same scene.

Baseline: one worker of the embedded cluster, same scene and settings, in the same run; the two-worker row gives
the scaling ratio (2.0 would be perfect on two idle cores). Each cluster is warmed first, and what that costs is
printed apart: a fresh worker's first task (import bpy, probe the engine, open the .blend) and its first frame.
Run: ``.venv/bin/python bench/render_farm.py [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "render_farm"))

from scenes import write_moving_cube_scene  # noqa: E402

from apollo_blender_core.render_farm import FarmResult, RenderSettings, farm_client, render_scene  # noqa: E402


def timed_job(scene: Path, settings: RenderSettings, workers: int, frames: int, scratch: Path) -> dict[str, float]:
    """Warm a fresh cluster of ``workers`` (one frame each), then render ``frames`` frames; the figures."""
    with farm_client(workers, blender_threads=1) as client:
        warm = render_scene(client, scene, scratch / f"warm{workers}", settings=settings, frames=(1, workers),
                            chunk=1, progress=False)
        run = render_scene(client, scene, scratch / f"run{workers}", settings=settings, frames=(1, frames),
                           progress=False)
    first_frame = max(report.seconds or 0.0 for report in warm.rendered.values())
    return {"warm_s": warm.elapsed_s, "first_frame_s": first_frame, "fps": frames / run.elapsed_s,
            "frame_s": _mean_frame_seconds(run), "workers_used": len({r.worker for r in run.rendered.values()})}


def _mean_frame_seconds(result: FarmResult) -> float:
    seconds = [report.seconds or 0.0 for report in result.rendered.values()]
    return sum(seconds) / len(seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames")
    args = parser.parse_args()
    runs = [("workbench 320x240 FXAA", RenderSettings(resolution=(320, 240), samples=1, threads=1), 24 if args.quick
             else 60), ("cycles 160x120, 4 samples", RenderSettings(engine="cycles", resolution=(160, 120), samples=4,
                                                                   threads=1), 12 if args.quick else 24)]
    with tempfile.TemporaryDirectory(prefix="apollo_farm_bench_") as folder:
        scratch = Path(folder)
        scene = write_moving_cube_scene(scratch / "cube.blend", frames=max(frames for _, _, frames in runs))
        print(f"{'engine':28} {'workers':>7} {'frames/s':>9} {'ratio':>6} {'s/frame':>8} {'first task s':>13} "
              f"{'first frame s':>14}")
        for label, settings, frames in runs:
            baseline = None
            for workers in (1, 2):
                figures = timed_job(scene, settings, workers, frames, scratch / label.split()[0])
                baseline = baseline or figures["fps"]
                print(f"{label:28} {workers:>7} {figures['fps']:>9.2f} {figures['fps'] / baseline:>5.2f}x "
                      f"{figures['frame_s']:>8.3f} {figures['warm_s']:>13.2f} {figures['first_frame_s']:>14.3f}"
                      + ("" if figures["workers_used"] == workers else f"  (only {figures['workers_used']} worked)"))
    print("ratio: frames/s against one worker; s/frame: mean render time of a frame inside a worker; first task: "
          "a warm-up job on a fresh cluster (bpy import, engine probe, .blend open, one frame per worker)")


if __name__ == "__main__":
    main()
