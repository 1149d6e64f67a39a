"""Real logs benchmark: the time from a public bag to its default still, ``apollo-blender replay BAG --render
still.png`` with default options, for each log of ``../shared/data/bags/real_world`` (a 2-D laser run, a humanoid's
coloured depth cloud, an outdoor robot's odometry without TF). Prints wall and CPU time per stage (plan: read, robot,
plan, displays; scene: Blender objects, camera; render: the Workbench still) and the picture's size; the baseline in
the same process is reading the same bag with rosbags and deserialising every message (what a script of one's own
needs before it draws anything).

    .venv/bin/python bench/real_logs.py            # the default still: preview quality, 960x540 Workbench
    .venv/bin/python bench/real_logs.py --quick    # 320x180
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "bags" / "real_world"
LOGS = {"laser_grid_run1": "run1_fixed.bag", "jsk_watercan": "watercan.bag", "husky_localization": "test1.bag"}


def rosbags_read(bag: Path) -> tuple[float, int]:
    """Wall seconds to read and deserialise every message of ``bag`` with rosbags, and the message count."""
    from rosbags.highlevel import AnyReader

    t = time.perf_counter()
    count = 0
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    return time.perf_counter() - t, count


def still(bag: Path, out: Path, resolution: tuple[int, int]) -> tuple[dict[str, float], dict[str, float], str]:
    """Bag to default still as the CLI does; wall and CPU seconds per stage, and the summary's first line."""
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.scene_plan import plan_scene

    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    for stage in ("plan", "scene", "render"):
        t, c = time.perf_counter(), time.process_time()
        if stage == "plan":
            plan = plan_scene(bag, still=True, resolution=resolution)
        elif stage == "scene":
            result = apply_scene_plan(plan)
        else:
            result.render(out, resolution=resolution)
        wall[stage], cpu[stage] = time.perf_counter() - t, time.process_time() - c
    wall["total"], cpu["total"] = sum(wall.values()), sum(cpu.values())
    return wall, cpu, result.summary().splitlines()[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="320x180 stills instead of 960x540")
    args = parser.parse_args()
    resolution = (320, 180) if args.quick else (960, 540)
    folder = Path(tempfile.mkdtemp(prefix="apollo_bench_real_logs_"))
    os.environ.setdefault("APOLLO_BLENDER_CACHE", str(folder / "cache"))
    missing = [name for name, bag in LOGS.items() if not (SHARED / name / bag).is_file()]
    if missing:
        print(f"error: the shared test data is not at {SHARED} ({', '.join(missing)} missing)", file=sys.stderr)
        return 2
    print(f"bag -> default still ({resolution[0]}x{resolution[1]} Workbench), load {os.getloadavg()[0]:.1f}")
    print(f"{'log':<20} {'rosbags read':>13} {'plan':>12} {'scene':>12} {'render':>12} {'total':>12} {'ratio':>6}")
    for name, file in LOGS.items():
        bag = SHARED / name / file
        base, count = rosbags_read(bag)
        wall, cpu, line = still(bag, folder / f"{name}.png", resolution)

        cells = {stage: f"{wall[stage]:.2f}/{cpu[stage]:.2f}" for stage in wall}
        print(f"{name:<20} {base:>12.2f}s {cells['plan']:>12} {cells['scene']:>12} {cells['render']:>12} "
              f"{cells['total']:>12} {wall['total'] / base:>5.1f}x")
        print(f"  {count} messages; {line}")
    print("(plan, scene, render and total: wall/CPU seconds; ratio: total wall over the rosbags read)")
    print(f"stills in {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
