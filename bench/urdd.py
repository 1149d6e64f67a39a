"""URDD build speed: UR5, Panda and PR2; plain meshes + hulls, then decompositions, cold and cached.

Rows per robot: the plain-mesh + convex-hull build (no decomposition); the decomposition stage cold with one job
(the baseline, measured in the same process) and with one job per core (ratio = speed-up); the complete cold build;
a rebuild of the unchanged robot (the folder's up-to-date stamp); and a forced rebuild whose decompositions come
from the content-hash cache (ratios against the complete cold build). Every cold row uses an empty cache.

Run: ``.venv/bin/python bench/urdd.py [--quick] [--full]``. Default: UR5 and Panda complete, PR2 plain + hull
(about 2 min on 2 shared cores); ``--quick``: UR5 only; ``--full``: PR2 decompositions too (several minutes).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from apollo_blender_core.cli.options import WORKERS, add_alias
from apollo_blender_core.urdd import build_urdd
from apollo_blender_core.urdd.robots import load_robot

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("APOLLO_SHARED_DATA", ROOT.parent / "shared" / "data")) / "urdf"
ROBOTS = {
    "ur5": DATA / "ur5/ur_description/urdf/ur5.urdf",
    "panda": DATA / "panda/moveit_resources_panda_description/urdf/panda.urdf",
    "pr2": DATA / "pr2/moveit_resources_pr2_description/urdf/robot.xml",
}


def timed(**kwargs: object) -> tuple[float, object]:
    start = time.perf_counter()
    report = build_urdd(progress=False, **kwargs)  # type: ignore[arg-type]
    return time.perf_counter() - start, report


def bench_robot(name: str, path: Path, work: Path, decompositions: bool, jobs: int) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = []
    robot = load_robot(path)
    t_plain, plain = timed(source=robot, root=work / "plain", decomposition=False, cache_dir=None)
    rows.append((name, "plain + hull, cold", f"{t_plain:.2f}", "", "", f"{plain.hull_links} hulls"))  # type: ignore[attr-defined]
    if not decompositions:
        return rows
    t_one, one = timed(source=robot, root=work / "one", cache_dir=work / "cache_one", jobs=1)
    t_cold, cold = timed(source=robot, root=work / "full", cache_dir=work / "cache", jobs=jobs)
    decomposition_one = one.seconds["decomposition"]  # type: ignore[attr-defined]
    decomposition_n = cold.seconds["decomposition"]  # type: ignore[attr-defined]
    pieces = cold.decomposition_pieces  # type: ignore[attr-defined]
    rows.append((name, "decomposition stage, 1 job", f"{decomposition_one:.2f}", "(baseline)", "1.00", ""))
    rows.append((name, f"decomposition stage, {jobs} jobs", f"{decomposition_n:.2f}", f"{decomposition_one:.2f}",
                 f"{decomposition_one / decomposition_n:.2f}x faster", f"{pieces} pieces"))
    rows.append((name, f"complete, cold ({jobs} jobs)", f"{t_cold:.2f}", "", "", f"{t_one:.2f} s with 1 job"))
    t_same, same = timed(source=path, root=work / "full", cache_dir=work / "cache", jobs=jobs)
    assert same.reused  # type: ignore[attr-defined]
    rows.append((name, "rebuild, unchanged (stamp)", f"{t_same:.3f}", f"{t_cold:.2f}", f"{t_cold / t_same:.0f}x faster",
                 "includes loading the URDF"))
    t_cached, cached = timed(source=path, root=work / "full", cache_dir=work / "cache", jobs=jobs, force=True)
    rows.append((name, "forced rebuild, cached decomp.", f"{t_cached:.2f}", f"{t_cold:.2f}",
                 f"{t_cold / t_cached:.1f}x faster", f"{cached.cache_hits} cache hits"))  # type: ignore[attr-defined]
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="UR5 only")
    parser.add_argument("--full", action="store_true", help="PR2 decompositions too (several minutes)")
    add_alias(parser, "--jobs", WORKERS.add(parser, note="here the decompositions'", default=os.cpu_count() or 1))
    args = parser.parse_args()
    missing = [str(p) for p in ROBOTS.values() if not p.exists()]
    if missing:
        print(f"error: needs the shared test data ({', '.join(missing)}); set APOLLO_SHARED_DATA", file=sys.stderr)
        return 1
    plan = [("ur5", True)] if args.quick else [("ur5", True), ("panda", True), ("pr2", args.full)]
    rows: list[tuple[str, ...]] = []
    with tempfile.TemporaryDirectory(prefix="apollo_bench_urdd_") as tmp:
        for name, decompositions in plan:
            rows.extend(bench_robot(name, ROBOTS[name], Path(tmp) / name, decompositions, args.workers))
    header = ("robot", "what", "seconds", "baseline s", "ratio", "note")
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    print(f"URDD build ({os.cpu_count()} cores, {args.workers} workers)")
    for row in [header, *rows]:
        print("  ".join(str(cell).ljust(width) for cell, width in zip(row, widths, strict=True)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
