"""Figure benchmark: the time from a real log to its default paper figure (6 ghosts, the tool's trail, the legend;
``apollo-blender figure LOG --render fig.png``), per stage: plan (read the log and plan the replay), figure plan
(ghost poses, cameras, layout), scene (the replayed Blender scene), ghosts (the copies, sharing the robot's meshes),
render (every panel) and page (PNG + PDF). The baseline in the same process is the replay's own still of the same
scene at the same pixels, without ghosts (``replay --render``): the figure's cost is printed as a ratio to it.

    .venv/bin/python bench/figure.py                 # the PR2's real joint states, 3.5 in at 300 dpi, Workbench
    .venv/bin/python bench/figure.py --quick         # at 100 dpi
    .venv/bin/python bench/figure.py --engine cycles --samples 16

The logs come from ../shared/data (the PR2's joint states and the UR5e-free laser run); without it the benchmark
says so and exits.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
PR2 = DATA / "bags" / "ros1" / "pr2_joint_states"


def timed(stages: dict[str, tuple[float, float]], name: str, call: Any, *args: Any, **kwargs: Any) -> Any:
    """Run ``call`` and record its wall and CPU seconds under ``name``."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = call(*args, **kwargs)
    stages[name] = (time.perf_counter() - wall, time.process_time() - cpu)
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a 100 dpi page instead of 300 dpi")
    parser.add_argument("--engine", default="workbench", choices=("workbench", "eevee", "cycles"))
    parser.add_argument("--samples", type=int, default=None, help="render samples (default: the engine's)")
    args = parser.parse_args()
    if not PR2.is_dir():
        print(f"the figure benchmark needs the PR2 bag of the shared data at {PR2}; it is absent")
        return 0
    folder = Path(tempfile.mkdtemp(prefix="apollo_bench_figure_"))
    os.environ.setdefault("APOLLO_BLENDER_CACHE", str(folder / "cache"))

    import bpy

    from apollo_blender_core.blender.figure import apply_figure_plan, render_panels
    from apollo_blender_core.blender.render import render_still
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.figure.model import FigureOptions
    from apollo_blender_core.planning.figure.page import compose_page
    from apollo_blender_core.planning.figure.plan import figure_span, plan_figure
    from apollo_blender_core.planning.replay_plan import ReplayOptions
    from apollo_blender_core.planning.scene_plan import plan_scene

    options = FigureOptions(dpi=100 if args.quick else 300)
    start_s, end_s = figure_span(options)
    stages: dict[str, tuple[float, float]] = {}
    scene_plan = timed(stages, "plan", plan_scene, PR2 / "joint_states_indexed.bag",
                       ReplayOptions(start_s=start_s, end_s=end_s), urdf=PR2 / "pr2.urdf",
                       package_paths={"pr2_description": DATA / "urdf" / "pr2" / "moveit_resources_pr2_description"
                                      / "urdf"}, still=True, default_trails="figure")
    figure = timed(stages, "figure plan", plan_figure, scene_plan, options)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = timed(stages, "scene", apply_scene_plan, scene_plan)
    engine = args.engine.upper()
    size = figure.layout.panel_px

    # baseline (same process): the replay's own still of this scene, at the panel's pixels and the last frame,
    # after a tiny render that pays the engine's start-up (shaders, kernels) for both
    last = int(figure.panels[0].frame)
    render_still(folder / "warm.png", frame=last, engine=engine, resolution=(32, 32), samples=1)
    wall, cpu = time.perf_counter(), time.process_time()
    render_still(folder / "still.png", frame=last, engine=engine, resolution=size, samples=args.samples)
    still = (time.perf_counter() - wall, time.process_time() - cpu)

    timed(stages, "ghosts", apply_figure_plan, result, figure)
    panels = timed(stages, "render", render_panels, result.scene, folder / "panels", engine=engine,
                   samples=args.samples)
    timed(stages, "page", compose_page, figure.layout, panels, figure.panels, figure.legend, folder / "fig.png",
          folder / "fig.pdf")
    total = sum(wall for wall, _ in stages.values())
    total_cpu = sum(cpu for _, cpu in stages.values())

    print(f"figure benchmark: the PR2's real joint states, {len(figure.ghosts)} ghosts, {engine.lower()}, page "
          f"{figure.layout.size_px[0]}x{figure.layout.size_px[1]} px ({len(figure.panels)} panel of "
          f"{size[0]}x{size[1]}), load {os.getloadavg()[0]:.1f}")
    for name, (wall, cpu) in stages.items():
        print(f"  {name:<12} {wall:7.2f} s wall {cpu:7.2f} s CPU")
    print(f"  {'total':<12} {total:7.2f} s wall {total_cpu:7.2f} s CPU")
    print(f"baseline: the replay's still of the same scene, same pixels: {still[0]:.2f} s wall, {still[1]:.2f} s CPU")
    print(f"ratio: ghosts + render + page / still = "
          f"{(stages['ghosts'][0] + stages['render'][0] + stages['page'][0]) / still[0]:.2f}x; "
          f"the whole figure / (plan + scene + still) = "
          f"{total / (stages['plan'][0] + stages['scene'][0] + still[0]):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
