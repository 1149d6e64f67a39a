"""Bulk keyframing: numpy arrays in, F-curves out (``keyframe_points.add`` + ``foreach_set``, never per key).

Writing a range replaces the keys already inside ``[min(frames), max(frames)]``; keys outside it are kept.
Version differences (slotted actions and the rest) are handled by :mod:`.compat`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender import compat
from apollo_blender_core.errors import ReplayError

_INTERPOLATION_ENUM = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items
_HANDLE_ENUM = bpy.types.Keyframe.bl_rna.properties["handle_left_type"].enum_items
INTERPOLATIONS: tuple[str, ...] = tuple(item.identifier for item in _INTERPOLATION_ENUM)
_INTERPOLATION_CODES = {item.identifier: int(item.value) for item in _INTERPOLATION_ENUM}
_INTERPOLATION_NAMES = {code: name for name, code in _INTERPOLATION_CODES.items()}
_BEZIER = _INTERPOLATION_CODES["BEZIER"]
_AUTO_CLAMPED = int(_HANDLE_ENUM["AUTO_CLAMPED"].value)
_SMALL_APPEND = 16  # up to this many keys after the last one are appended key by key
_HANDLE_FREE = {_INTERPOLATION_CODES["LINEAR"], _INTERPOLATION_CODES["CONSTANT"]}
# Keyframe enums (interpolation, handle types, easing) are bytes in Blender: a uint8 buffer is copied straight in
# or out by foreach_set/foreach_get, while an int32 one is converted item by item (about ten times slower)
KEY_ENUM_DTYPE = np.uint8

Channel = tuple[Any, str, int, str | None]
"""One keyed property entry: ``(id_block, data_path, index, group)``."""


def interpolation_code(interpolation: str) -> int:
    """Blender's enum value of a keyframe interpolation name (``"LINEAR"``, ``"CONSTANT"``, ...)."""
    code = _INTERPOLATION_CODES.get(interpolation.upper())
    if code is None:
        raise ReplayError(f"unknown keyframe interpolation {interpolation!r}; use one of {list(INTERPOLATIONS)}")
    return code


def _describe(channels: Sequence[Channel]) -> str:
    return "keyframing " + ", ".join(f"{getattr(id_block, 'name', id_block)!s}.{data_path}[{index}]"
                                     for id_block, data_path, index, _ in channels)


def _checked_keys(frames: ArrayLike, values: ArrayLike, channels: Sequence[Channel]) -> tuple[np.ndarray,
                                                                                                np.ndarray]:
    """``frames (n,)`` and ``values (n, len(channels))`` as float64, finite and sorted by frame, each frame once."""
    frames_arr = np.asarray(frames, dtype=np.float64).reshape(-1)
    values_arr = np.asarray(values, dtype=np.float64)
    if values_arr.shape != (frames_arr.size, len(channels)):
        count = values_arr.shape[0] if values_arr.ndim == 2 else values_arr.size
        raise ReplayError(f"{_describe(channels)}: got {frames_arr.size} frames but {count} values; "
                          "pass one value per frame")
    if frames_arr.size == 0:
        raise ReplayError(f"{_describe(channels)}: no frames given; pass at least one frame")
    if frames_arr.size == 1:  # frame-by-frame scripts: skip the array machinery
        if not (math.isfinite(frames_arr[0]) and all(map(math.isfinite, values_arr[0].tolist()))):
            raise ReplayError(f"{_describe(channels)}: frames and values must be finite (found NaN or inf)")
        return frames_arr, values_arr
    if not np.isfinite(frames_arr).all() or not np.isfinite(values_arr).all():
        raise ReplayError(f"{_describe(channels)}: frames and values must be finite (found NaN or inf)")
    steps = np.diff(frames_arr)
    if (steps <= 0).any():  # not already increasing (the usual case skips the sort)
        order = np.argsort(frames_arr, kind="stable")
        frames_arr, values_arr = frames_arr[order], values_arr[order]
        steps = np.diff(frames_arr)
        if (steps == 0).any():
            raise ReplayError(f"{_describe(channels)}: frame {frames_arr[1:][steps == 0][0]:g} is given twice; "
                              "pass each frame once")
    return frames_arr, values_arr


def keyframe_channel(
    id_block: Any,
    data_path: str,
    index: int,
    frames: ArrayLike,
    values: ArrayLike,
    *,
    interpolation: str = "LINEAR",
    group: str | None = None,
) -> Any:
    """Key ``id_block.<data_path>[index]`` at every frame in one bulk write; returns the F-curve.

    Args:
        id_block: any animatable ID (object, material, ...).
        data_path: RNA path, e.g. ``"rotation_euler"``, ``"color"``, ``"hide_render"``.
        index: array index (0 for scalar properties).
        frames: (n,) frame numbers (floats allowed: subframes); each at most once.
        values: (n,) values, or one scalar for every frame.
        interpolation: Blender interpolation mode for the new keys (``"LINEAR"``, ``"CONSTANT"``, ``"BEZIER"``...).
        group: optional channel group name.

    Existing keys in ``[min(frames), max(frames)]`` are replaced; others stay.
    """
    values_arr = np.asarray(values, dtype=np.float64)
    if values_arr.ndim == 0:
        values_arr = np.full(np.asarray(frames).size, float(values_arr))
    return keyframe_block([(id_block, data_path, index, group)], frames, values_arr.reshape(-1, 1),
                          interpolation=interpolation)[0]


def keyframe_block(channels: Sequence[Channel], frames: ArrayLike, values: ArrayLike, *,
                   interpolation: str = "LINEAR") -> list[Any]:
    """Key several channels on the same frames: column ``i`` of ``values (n, len(channels))`` goes to
    ``channels[i] = (id_block, data_path, index, group)``; returns the F-curves.

    Frames and values are checked once for the whole block and the ``co`` arrays of all F-curves are written
    through one float32 buffer; each channel is otherwise keyed as by :func:`keyframe_channel`.
    """
    frames_arr, values_arr = _checked_keys(frames, values, channels)
    code = interpolation_code(interpolation)
    lengths: dict[tuple[int, str], int] = {}  # each property resolved once, however many of its indices are keyed
    for id_block, data_path, index, _ in channels:
        length = lengths.get((id(id_block), data_path))
        if length is None:
            length = lengths[(id(id_block), data_path)] = _keyable_length(id_block, data_path, index)
        if not 0 <= index < length:
            raise ReplayError(f"{_describe([(id_block, data_path, index, None)])}: index {index} is outside "
                              f"0..{length - 1}")
    curves = [compat.fcurve_for(*channel) for channel in channels]
    # one co buffer, its frames written once and its values per channel: Blender copies it in each time
    co = np.empty((frames_arr.size, 2), dtype=np.float32)
    co[:, 0] = frames_arr
    codes = np.full(frames_arr.size, code, dtype=KEY_ENUM_DTYPE)
    for fcurve, row in zip(curves, values_arr.T, strict=True):
        co[:, 1] = row
        _replace_keys(fcurve, frames_arr, row, co, codes)
    return curves


def _replace_keys(fcurve: Any, frames: np.ndarray, values: np.ndarray, co: np.ndarray, codes: np.ndarray) -> None:
    """Write the keys ``co (n, 2)`` (float32 ``frames``, ``values``; interpolation ``codes (n,)``) over those of
    ``fcurve`` in their range."""
    code = int(codes[0])
    points = fcurve.keyframe_points
    n_old = len(points)
    # keys store float32 frames: the range is compared in float32 too, so a key on the same frame is always replaced
    first, last = co[0, 0], co[-1, 0]
    if n_old and frames.size <= _SMALL_APPEND and first > np.float32(points[n_old - 1].co[0]):
        _append_small(fcurve, frames, values, code)
        return
    if n_old:
        old = _read_keys(fcurve)
        keep = (old["co"][:, 0] < first) | (old["co"][:, 0] > last)
        compat.clear_keyframe_points(fcurve)
        if np.any(keep):
            kept = {name: array[keep] for name, array in old.items()}
            _write_merged(fcurve, kept, co, code)
            return
    _write_new(fcurve, co, codes)


def _keyable_length(id_block: Any, data_path: str, index: int) -> int:
    """How many entries ``id_block.<data_path>`` has (1 for a scalar); a clear error when it cannot be keyed."""
    try:
        target = id_block.path_resolve(data_path)
    except (ValueError, AttributeError):
        raise ReplayError(f"{_describe([(id_block, data_path, index, None)])}: {type(id_block).__name__} has no "
                          f"property {data_path!r}; check the path") from None
    if isinstance(target, str):
        raise ReplayError(f"{_describe([(id_block, data_path, index, None)])}: a text property is not animatable")
    try:
        return len(target)
    except TypeError:
        return 1


def keyframe_channels(
    id_block: Any,
    data_path: str,
    frames: ArrayLike,
    values: ArrayLike,
    *,
    indices: Sequence[int] | None = None,
    interpolation: str = "LINEAR",
    group: str | None = None,
) -> list[Any]:
    """Key several array entries of one property at once: ``values`` is ``(n, k)`` for ``indices`` (default
    ``0..k-1``), e.g. a ``(n, 3)`` location track or a ``(n, 4)`` colour track. Returns the F-curves."""
    values_arr = np.asarray(values, dtype=np.float64)
    if values_arr.ndim != 2:
        raise ReplayError(f"keyframing {data_path}: values must be (n_frames, n_channels), got {values_arr.shape}")
    chosen = list(range(values_arr.shape[1])) if indices is None else list(indices)
    if len(chosen) != values_arr.shape[1]:
        raise ReplayError(
            f"keyframing {data_path}: {values_arr.shape[1]} value columns but {len(chosen)} indices {chosen}"
        )
    return keyframe_block([(id_block, data_path, index, group) for index in chosen], frames, values_arr,
                          interpolation=interpolation)


def keyframe_visibility(obj: Any, frames: ArrayLike, visible: ArrayLike, *, render: bool = True,
                        viewport: bool = True) -> None:
    """Key an object's visibility (``hide_render`` / ``hide_viewport``) with CONSTANT interpolation.

    Args:
        obj: a Blender object.
        frames: (n,) frames at which the visibility changes.
        visible: (n,) booleans (or one bool for all frames): True shows the object from that frame on.
    """
    hidden = ~np.asarray(visible, dtype=bool)
    if render:
        keyframe_channel(obj, "hide_render", 0, frames, hidden.astype(np.float64), interpolation="CONSTANT")
    if viewport:
        keyframe_channel(obj, "hide_viewport", 0, frames, hidden.astype(np.float64), interpolation="CONSTANT")


def visibility_keys_for_spans(spans: ArrayLike, *, hidden_before: float | None = None) -> tuple[np.ndarray,
                                                                                                np.ndarray]:
    """Turn visible spans ``[(start, end), ...]`` (frames, end exclusive) into ``(frames, visible)`` keys.

    The object is hidden before the first span (from ``hidden_before``, default ``first start - 1``), shown on
    ``start`` and hidden again on ``end``. Touching or overlapping spans are merged.
    """
    spans_arr = np.asarray(spans, dtype=np.float64).reshape(-1, 2)
    if spans_arr.size == 0:
        raise ReplayError("visibility spans: none given; pass at least one (start, end) pair")
    if np.any(spans_arr[:, 1] <= spans_arr[:, 0]):
        bad = spans_arr[spans_arr[:, 1] <= spans_arr[:, 0]][0]
        raise ReplayError(f"visibility span ({bad[0]:g}, {bad[1]:g}) ends before it starts; use start < end")
    spans_arr = spans_arr[np.argsort(spans_arr[:, 0], kind="stable")]
    merged: list[list[float]] = []
    for start, end in spans_arr:
        if merged and start <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], end)
        else:
            merged.append([float(start), float(end)])
    first = merged[0][0]
    before = first - 1.0 if hidden_before is None else float(hidden_before)
    frames: list[float] = [] if before >= first else [before]
    visible: list[bool] = [] if before >= first else [False]
    for start, end in merged:
        frames += [start, end]
        visible += [True, False]
    return np.asarray(frames), np.asarray(visible)


def keyframe_visibility_spans(obj: Any, spans: ArrayLike, *, hidden_before: float | None = None,
                              render: bool = True, viewport: bool = True) -> None:
    """Show ``obj`` only during the given spans ``[(start, end), ...]`` (frames, end exclusive)."""
    frames, visible = visibility_keys_for_spans(spans, hidden_before=hidden_before)
    keyframe_visibility(obj, frames, visible, render=render, viewport=viewport)


def fcurve_keys(fcurve: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(frames, values)`` of every key of ``fcurve``, as (n,) float64 arrays."""
    n = len(fcurve.keyframe_points)
    co = np.empty(2 * n, dtype=np.float32)
    fcurve.keyframe_points.foreach_get("co", co)
    co = co.reshape(n, 2).astype(np.float64)
    return co[:, 0], co[:, 1]


def _read_keys(fcurve: Any) -> dict[str, np.ndarray]:
    points = fcurve.keyframe_points
    n = len(points)
    keys: dict[str, np.ndarray] = {}
    for name, width, dtype in (("co", 2, np.float32), ("handle_left", 2, np.float32),
                               ("handle_right", 2, np.float32), ("interpolation", 1, KEY_ENUM_DTYPE),
                               ("handle_left_type", 1, KEY_ENUM_DTYPE), ("handle_right_type", 1, KEY_ENUM_DTYPE),
                               ("easing", 1, KEY_ENUM_DTYPE)):
        buffer = np.empty(n * width, dtype=dtype)
        points.foreach_get(name, buffer)
        keys[name] = buffer.reshape(n, width) if width > 1 else buffer
    return keys


def _append_small(fcurve: Any, frames: np.ndarray, values: np.ndarray, code: int) -> None:
    """A few keys after the last one (a frame-by-frame script): set them one by one instead of rewriting the
    whole curve, so such loops stay linear in the number of frames."""
    points = fcurve.keyframe_points
    n_old = len(points)
    points.add(frames.size)
    interpolation = _INTERPOLATION_NAMES[code]
    for i, (frame, value) in enumerate(zip(frames.tolist(), values.tolist(), strict=True)):
        key = points[n_old + i]
        key.co = key.handle_left = key.handle_right = (frame, value)
        key.interpolation = interpolation
    if code not in _HANDLE_FREE:
        fcurve.update()


def _write_new(fcurve: Any, co: np.ndarray, codes: np.ndarray) -> None:
    points = fcurve.keyframe_points
    points.add(co.shape[0])
    points.foreach_set("co", co.reshape(-1))
    code = int(codes[0])
    if code != _BEZIER:  # new keys are BEZIER already
        points.foreach_set("interpolation", codes)
    if code in _HANDLE_FREE:
        # keys are written sorted, and LINEAR/CONSTANT segments never read handles, so the costly sort and handle
        # pass of fcurve.update() (half the time of a bulk write) is skipped; Blender recomputes handles itself
        # when someone edits these keys or switches them to BEZIER
        return
    fcurve.update()


def _write_merged(fcurve: Any, kept: dict[str, np.ndarray], co_new: np.ndarray, code: int) -> None:
    n_new, n_kept = co_new.shape[0], kept["co"].shape[0]
    merged = {
        "co": np.concatenate([kept["co"], co_new]),
        "handle_left": np.concatenate([kept["handle_left"], co_new]),
        "handle_right": np.concatenate([kept["handle_right"], co_new]),
        "interpolation": np.concatenate([kept["interpolation"], np.full(n_new, code, dtype=KEY_ENUM_DTYPE)]),
        "handle_left_type": np.concatenate([kept["handle_left_type"],
                                            np.full(n_new, _AUTO_CLAMPED, dtype=KEY_ENUM_DTYPE)]),
        "handle_right_type": np.concatenate([kept["handle_right_type"],
                                             np.full(n_new, _AUTO_CLAMPED, dtype=KEY_ENUM_DTYPE)]),
        "easing": np.concatenate([kept["easing"], np.zeros(n_new, dtype=KEY_ENUM_DTYPE)]),
    }
    order = np.argsort(merged["co"][:, 0], kind="stable")
    points = fcurve.keyframe_points
    points.add(n_kept + n_new)
    # types first: setting a handle type can move handles, so the handle positions are written after them
    for name in ("interpolation", "handle_left_type", "handle_right_type", "easing", "co", "handle_left",
                 "handle_right"):
        points.foreach_set(name, np.ascontiguousarray(merged[name][order]).reshape(-1))
    fcurve.update()
