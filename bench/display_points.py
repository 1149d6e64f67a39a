"""Point-cloud display cost: planning and applying a 5-minute 10 Hz stream of 20k-point clouds at the default
decimation, then evaluating frames in Blender.

Run by hand: ``.venv/bin/python bench/display_points.py [--messages 3000] [--points 20000] [--points-per-block N]``.
The clouds are made on access (as a lazily decoding reader would hand them over), so the input never sits in memory
whole. Baselines, in this process: for planning, the same number of clouds moved into the fixed frame with plain
numpy and nothing else; for a frame's evaluation, the topic applied as one object holding every point (against the
applier's time blocks)."""

from __future__ import annotations

import argparse
import resource
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from apollo_blender_core.planning.displays import DisplayMessages, plan_displays
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, PointCloud

S = 1_000_000_000


class LazyClouds(Sequence[Any]):
    """``n`` clouds of ``points`` points in ``base``, each built when read (with intensities)."""

    def __init__(self, n: int, points: int) -> None:
        self.n, self.points = n, points
        self.block = np.random.default_rng(0).uniform(-20, 20, (points, 3))
        self.intensity = np.random.default_rng(1).uniform(0, 100, points).astype(np.float32)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, k: Any) -> Any:
        return PointCloud("base", (k * S) // 10, self.block + 0.01 * k, None, None, self.intensity, 1, self.points, ())


def lookup(target: str, source: str, stamps: Any) -> Any:
    T = np.tile(np.eye(4), (len(stamps), 1, 1))
    T[:, 0, 3] = np.asarray(stamps) / S
    return T


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def evaluate_frames(track: Any, points_per_block: int, label: str) -> float:
    """Apply ``track`` in an empty scene split into blocks of ``points_per_block`` points; print and return the
    mean seconds of ``frame_set`` plus reading the evaluated points of the visible objects, over frames spread
    through the replay."""
    import bpy

    from apollo_blender_core.blender.displays.points import apply_points

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    collection = bpy.data.collections.new(track.collection_name)
    scene.collection.children.link(collection)
    before = rss_mb()
    start = time.perf_counter()
    objects = apply_points(track, collection, points_per_block)
    apply_s = time.perf_counter() - start
    scene.frame_set(1)  # the first evaluation builds the depsgraph
    frames = np.linspace(100, int(track.geometry.end_frame.max(initial=100)) - 100, 12).astype(int)
    shown = []
    start = time.perf_counter()
    for frame in frames.tolist():
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        geometries = [obj.evaluated_get(depsgraph).evaluated_geometry() for obj in objects if not obj.hide_viewport]
        shown.append(sum(len(g.pointcloud.points) for g in geometries if g.pointcloud is not None))
    per_frame = (time.perf_counter() - start) / frames.size
    print(f"{label}: {len(objects)} objects, apply {apply_s:.2f} s (peak RSS {before:.0f} -> {rss_mb():.0f} MB); "
          f"frame_set + evaluation {per_frame * 1000:.1f} ms per frame; points shown {shown}")
    return per_frame


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--messages", type=int, default=3000)
    parser.add_argument("--points", type=int, default=20_000)
    parser.add_argument("--points-per-block", type=int, default=None, help="default: the applier's")
    args = parser.parse_args()
    clouds = LazyClouds(args.messages, args.points)
    start = time.perf_counter()
    for k in range(len(clouds)):
        T = lookup("world", "base", [k])[0]
        clouds[k].points @ T[:3, :3].T + T[:3, 3]
    baseline = time.perf_counter() - start
    frames_ns = np.arange(0, args.messages * S // 10 + 1, S // 30, dtype=np.int64)  # 30 fps replay
    topic = DisplayMessages("/points", POINT_CLOUD2_TYPE, (np.arange(args.messages) * S) // 10, clouds)
    before = rss_mb()
    start = time.perf_counter()
    (track,) = plan_displays([topic], frames_ns, np.arange(1, frames_ns.size + 1), "world", lookup)
    plan_s = time.perf_counter() - start
    print(f"input: {args.messages} clouds x {args.points} points; kept {track.counts.kept} messages, "
          f"{track.counts.points_kept} points; {track.problems}")
    print(f"plan: {plan_s:.2f} s ({plan_s / baseline:.2f} x the numpy-only baseline {baseline:.2f} s); "
          f"peak RSS {before:.0f} -> {rss_mb():.0f} MB")
    from apollo_blender_core.blender.displays.points import POINTS_PER_BLOCK

    per_block = args.points_per_block or POINTS_PER_BLOCK
    one_block = evaluate_frames(track, track.counts.points_kept + 1, "one object (baseline)")
    blocks = evaluate_frames(track, per_block, f"blocks of {per_block} points")
    print(f"per-frame evaluation: blocks {blocks * 1000:.1f} ms vs one object {one_block * 1000:.1f} ms "
          f"({one_block / blocks:.1f} x faster)")


if __name__ == "__main__":
    main()
