"""Render farm throughput: frames per second of one and of two single-thread Dask workers on the same scene, and
the wall time of the whole ``apollo-blender render`` command (cluster start-up included) with 1 and 2 workers.

Baseline: one worker of the embedded cluster, same scene and settings, in the same run; the two-worker row gives
the scaling ratio (2.0 would be perfect on two idle cores). Each cluster is warmed first, and what that costs is
printed apart: a fresh worker's first task (import bpy, probe the engine, open the .blend) and its first frame.
The end-to-end rows run the command as a user does (a new process, default threads) ``--repeat`` times each,
alternating 1 and 2 workers, and count the worker restarts and Dask log lines it printed.
Run: ``.venv/bin/python bench/render_farm.py [--quick] [--repeat R] [--only cli|throughput]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "render_farm"))

from scenes import write_moving_cube_scene  # noqa: E402

from apollo_blender_core.render_farm import FarmResult, RenderSettings, farm_client, render_scene  # noqa: E402

CLI_FRAMES = 24
CLI_RESOLUTION = "320x240"
DASK_LOG_MARKS = ("distributed.", "Restarting worker", "Removing worker")


def timed_job(scene: Path, settings: RenderSettings, workers: int, frames: int, scratch: Path) -> dict[str, float]:
    """Warm a fresh cluster of ``workers`` (all started at once, one frame each), then render ``frames`` frames; the
    figures."""
    with farm_client(workers, blender_threads=1, lazy=False) as client:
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


def cli_job(scene: Path, workers: int, out: Path) -> tuple[float, int]:
    """Wall seconds of one ``apollo-blender render`` of :data:`CLI_FRAMES` Workbench frames in a new process, and
    how many Dask log lines (restarts, removed workers) it printed."""
    command = [sys.executable, "-m", "apollo_blender_core.cli", "render", str(scene), "-o", str(out), "--frames",
               f"1:{CLI_FRAMES}", "--engine", "workbench", "--samples", "1", "--resolution", CLI_RESOLUTION,
               "--workers", str(workers), "--quiet"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"the CLI failed ({done.returncode}):\n{done.stderr}")
    return seconds, sum(any(mark in line for mark in DASK_LOG_MARKS) for line in done.stderr.splitlines())


def cli_rows(scene: Path, scratch: Path, repeat: int) -> None:
    times: dict[int, list[float]] = {1: [], 2: []}
    dask_lines = {1: 0, 2: 0}
    for attempt in range(repeat):
        for workers in (1, 2):
            seconds, lines = cli_job(scene, workers, scratch / f"cli{workers}-{attempt}")
            times[workers].append(seconds)
            dask_lines[workers] += lines
    base = statistics.median(times[1])
    print(f"\nend-to-end `apollo-blender render`, {CLI_FRAMES} Workbench frames {CLI_RESOLUTION}, x{repeat}")
    print(f"{'workers':>7} {'median s':>9} {'min s':>6} {'max s':>6} {'ratio':>6} {'dask log lines':>15}")
    for workers, seconds in times.items():
        median = statistics.median(seconds)
        print(f"{workers:>7} {median:>9.2f} {min(seconds):>6.2f} {max(seconds):>6.2f} {base / median:>5.2f}x "
              f"{dask_lines[workers]:>15}")
    print("ratio: speed against one worker (above 1.00x is faster); load average now "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def throughput_rows(scene: Path, scratch: Path, runs: list[tuple[str, RenderSettings, int]]) -> None:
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames")
    parser.add_argument("--repeat", type=int, default=3, help="end-to-end CLI runs per worker count (default 3)")
    parser.add_argument("--only", choices=("cli", "throughput"), help="run one part only")
    args = parser.parse_args()
    runs = [("workbench 320x240 FXAA", RenderSettings(resolution=(320, 240), samples=1, threads=1), 24 if args.quick
             else 60), ("cycles 160x120, 4 samples", RenderSettings(engine="cycles", resolution=(160, 120), samples=4,
                                                                   threads=1), 12 if args.quick else 24)]
    print(f"load average at the start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="apollo_farm_bench_") as folder:
        scratch = Path(folder)
        scene = write_moving_cube_scene(scratch / "cube.blend", frames=max(CLI_FRAMES, *(f for _, _, f in runs)))
        if args.only != "cli":
            throughput_rows(scene, scratch, runs)
        if args.only != "throughput":
            cli_rows(scene, scratch, args.repeat)


if __name__ == "__main__":
    main()
