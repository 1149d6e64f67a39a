"""Merging keys into a primitive's F-curves: keys on the given frames are replaced, all others kept (queued
per-frame calls land between keys written earlier)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.animation import fcurve_keys, interpolation_code
from apollo_blender_core.model.transforms import continuous_quaternions

FloatArray = NDArray[np.float64]


def merge_keys(obj: Any, path: str, frames: FloatArray, values: FloatArray, interpolation: str, *,
               continuous: bool = False) -> None:
    """Add keys ``values (k, c)`` at ``frames (k,)`` to ``obj.<path>[0..c-1]``, replacing keys on the same frames
    and keeping all others. With ``continuous`` (quaternions) signs are fixed over the whole merged track."""
    code = interpolation_code(interpolation)
    curves = [compat.fcurve_for(obj, path, index) for index in range(values.shape[1])]
    old = [_read_keys(curve) for curve in curves]
    if continuous and all(np.array_equal(o[0], old[0][0]) for o in old):
        old_block = np.stack([o[1] for o in old], axis=1)
        all_frames, block, codes = _merged(old[0][0], old_block, old[0][2], frames, values, code)
        block = continuous_quaternions(block, axis=0)
        for index, curve in enumerate(curves):
            _write_keys(curve, all_frames, block[:, index], codes)
        return
    for index, (curve, (old_frames, old_values, old_codes)) in enumerate(zip(curves, old, strict=True)):
        all_frames, column, codes = _merged(old_frames, old_values[:, None], old_codes, frames,
                                            values[:, index:index + 1], code)
        _write_keys(curve, all_frames, column[:, 0], codes)


def _merged(old_frames: FloatArray, old_values: FloatArray, old_codes: NDArray[np.int32], frames: FloatArray,
            values: FloatArray, code: int) -> tuple[FloatArray, FloatArray, NDArray[np.int32]]:
    """Old keys not on ``frames`` plus the new ones, sorted by frame: ``(frames, values (k, c), codes)``."""
    keep = ~np.isin(old_frames, frames)
    all_frames = np.concatenate([old_frames[keep], frames])
    order = np.argsort(all_frames, kind="stable")
    block = np.concatenate([old_values[keep], values])[order]
    codes = np.concatenate([old_codes[keep], np.full(len(frames), code, np.int32)])[order]
    return all_frames[order], block, codes


def _read_keys(fcurve: Any) -> tuple[FloatArray, FloatArray, NDArray[np.int32]]:
    frames, values = fcurve_keys(fcurve)
    codes = np.empty(len(frames), dtype=np.int32)
    fcurve.keyframe_points.foreach_get("interpolation", codes)
    return frames, values, codes


def _write_keys(fcurve: Any, frames: FloatArray, values: FloatArray, codes: NDArray[np.int32]) -> None:
    points = fcurve.keyframe_points
    compat.clear_keyframe_points(fcurve)
    points.add(len(frames))
    co = np.column_stack([frames, values]).astype(np.float32)
    points.foreach_set("co", co.reshape(-1))
    points.foreach_set("interpolation", np.ascontiguousarray(codes, dtype=np.int32))
    fcurve.update()

