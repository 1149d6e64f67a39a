"""Pooled primitives: time to show N lines over F frames, three ways, in one process.

    baseline   the original toolbox's way: per frame and line, set the object's pose and visibility and call
               ``obj.keyframe_insert`` for each channel (timed on a slice, normalised per line-frame)
    per-frame  the paper's ``BlenderLineSet(n).set_line_at_frame(...)`` called N x F times
    bulk       one ``BlenderLineSet(n).set_lines(starts (F, N, 3), ends, frames)`` call

Run: ``.venv/bin/python bench/primitives.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import bpy
import numpy as np

from apollo_blender_core.blender.primitives import BlenderLineSet
from apollo_blender_core.planning.primitives import segment_poses


def _baseline(starts: np.ndarray, ends: np.ndarray) -> float:
    """Seconds per line-frame with per-key ``keyframe_insert`` (location, quaternion, scale, colour, visibility)."""
    F, N = starts.shape[:2]
    mesh = bpy.data.meshes.new("baseline")
    objects = []
    for i in range(N):
        obj = bpy.data.objects.new(f"baseline.{i}", mesh)
        obj.rotation_mode = "QUATERNION"
        bpy.context.scene.collection.objects.link(obj)
        objects.append(obj)
    poses = segment_poses(starts, ends, 0.01)
    start = time.perf_counter()
    for f in range(F):
        for i, obj in enumerate(objects):
            obj.location = poses.location[f, i]
            obj.rotation_quaternion = poses.rotation_wxyz[f, i]
            obj.scale = poses.scale[f, i]
            obj.hide_render = obj.hide_viewport = False
            for path in ("location", "rotation_quaternion", "scale", "color", "hide_render", "hide_viewport"):
                obj.keyframe_insert(path, frame=f + 1)
            obj.hide_render = obj.hide_viewport = True
            obj.keyframe_insert("hide_render", frame=f + 2)
            obj.keyframe_insert("hide_viewport", frame=f + 2)
    return (time.perf_counter() - start) / (F * N)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (a few seconds)")
    args = parser.parse_args()
    N, F, F_baseline = (10, 200, 20) if args.quick else (20, 2000, 500)
    rng = np.random.default_rng(0)
    starts = rng.normal(size=(F, N, 3))
    ends = starts + rng.normal(size=(F, N, 3))
    frames = np.arange(1, F + 1)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    per_baseline = _baseline(starts[:F_baseline], ends[:F_baseline])

    bpy.ops.wm.read_factory_settings(use_empty=True)
    lines = BlenderLineSet(N)
    t0 = time.perf_counter()
    for f in range(F):
        for i in range(N):
            lines.set_line_at_frame(starts[f, i], ends[f, i], int(frames[f]))
    lines.flush()  # the queued calls are written here (or by the frame-change/render/save handlers)
    per_frame = (time.perf_counter() - t0) / (F * N)
    objects_per_frame = len(bpy.data.objects)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bulk_set = BlenderLineSet(N)
    t0 = time.perf_counter()
    bulk_set.set_lines(starts, ends, frames)
    per_bulk = (time.perf_counter() - t0) / (F * N)

    print(f"{N} lines x {F} frames (baseline timed on {F_baseline} frames); {objects_per_frame} objects in the pool")
    print(f"{'method':<34} {'us / line-frame':>16} {'line-frames/s':>14} {'vs baseline':>12}")
    for name, per in (("baseline keyframe_insert per key", per_baseline),
                      ("set_line_at_frame (paper API)", per_frame), ("set_lines (bulk numpy)", per_bulk)):
        print(f"{name:<34} {per * 1e6:16.1f} {1.0 / per:14.0f} {per_baseline / per:11.1f}x")


if __name__ == "__main__":
    main()
