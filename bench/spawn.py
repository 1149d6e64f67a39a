"""Spawn speed: UR5 spawn time, then ghost copies that share mesh datablocks, against copies that build their own.

Rows: the first spawn (mesh files parsed and built; the one-off import of trimesh is timed apart), a spawn as a
later process does it (parsed meshes from the disk cache), a spawn into a fresh file (meshes already parsed in this
process), 50 ghost copies (time and RSS added per copy), and, as the
baseline in the same process, copies that build their own mesh datablocks (what re-importing meshes per spawn
costs at best). Run: ``.venv/bin/python bench/spawn.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import bpy

from apollo_blender_core.blender import mesh as blender_mesh
from apollo_blender_core.blender.robot_objects import ChainBlender
from apollo_blender_core.urdd.robots import load_robot

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("APOLLO_SHARED_DATA", ROOT.parent / "shared" / "data"))
UR5 = DATA / "urdf" / "ur5" / "ur_description" / "urdf" / "ur5.urdf"


def rss_mb() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _Unshared(ChainBlender):
    """The baseline: every copy loads and builds its own meshes (unique cache keys, nothing kept on disk)."""

    persistent_mesh_cache = False

    def _mesh_sources(self, style: str, link_index: int) -> list[tuple[str, object, str]]:
        return [(f"{key}:{self.name}", build, name) for key, build, name in super()._mesh_sources(style, link_index)]


def spawn_into_fresh_file(robot: object) -> float:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    start = time.perf_counter()
    ChainBlender.spawn(robot)
    return time.perf_counter() - start


def spawn_copies(cls: type[ChainBlender], robot: object, n: int) -> tuple[float, float]:
    """Spawn ``n`` more copies into the current file: (seconds, MB of RSS added) per copy."""
    rss_before = rss_mb()
    start = time.perf_counter()
    for _ in range(n):
        cls.spawn(robot)
    return (time.perf_counter() - start) / n, (rss_mb() - rss_before) / n


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 ghost copies instead of 50")
    parser.add_argument("--copies", type=int, default=None)
    args = parser.parse_args()
    n_copies = args.copies or (10 if args.quick else 50)
    n_baseline = 3 if args.quick else 5
    if not UR5.exists():
        print(f"error: needs the shared test data ({UR5}); set APOLLO_SHARED_DATA", file=sys.stderr)
        return 1
    start = time.perf_counter()
    import trimesh  # noqa: F401 - the one-off import cost, timed on its own

    import_s = time.perf_counter() - start
    robot = load_robot(UR5)
    with tempfile.TemporaryDirectory(prefix="apollo_bench_cache_") as cache:
        os.environ["APOLLO_BLENDER_CACHE"] = cache  # cold: nothing parsed before
        first_s = spawn_into_fresh_file(robot)
        blender_mesh._data_cache.clear()
        disk_s = spawn_into_fresh_file(robot)  # parsed meshes from the disk cache, as in a later process
    os.environ.pop("APOLLO_BLENDER_CACHE")
    fresh_s = spawn_into_fresh_file(robot)  # parsed meshes kept in this process
    n_files = len(blender_mesh._data_cache)

    ghost_s, ghost_mb = spawn_copies(ChainBlender, robot, n_copies)
    n_meshes = len(bpy.data.meshes)
    own_s, own_mb = spawn_copies(_Unshared, robot, n_baseline)

    print(f"bpy {bpy.app.version_string}; UR5 ({len(robot.links)} links, {n_files} meshes)")
    print(f"{'step':<48} {'time ms':>10} {'RSS MB':>8}")
    print(f"{'import trimesh (once per process)':<48} {import_s * 1e3:>10.1f} {'':>8}")
    print(f"{'first UR5 spawn (parse + build meshes)':<48} {first_s * 1e3:>10.1f} {'':>8}")
    print(f"{'UR5 spawn, later process (disk mesh cache)':<48} {disk_s * 1e3:>10.1f} {'':>8}")
    print(f"{'UR5 spawn into a fresh file (same process)':<48} {fresh_s * 1e3:>10.1f} {'':>8}")
    print(f"{f'ghost copy, shared meshes (mean of {n_copies})':<48} {ghost_s * 1e3:>10.2f} {ghost_mb:>8.2f}")
    print(f"{f'baseline: copy loading its own meshes ({n_baseline})':<48} {own_s * 1e3:>10.2f} {own_mb:>8.2f}")
    print(f"ghost vs own-mesh copy: {own_s / ghost_s:,.0f}x faster; mesh datablocks after {n_copies + 1} UR5s: "
          f"{n_meshes}  (aims: first spawn < 500 ms, copy < 20 ms and < 1 MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
