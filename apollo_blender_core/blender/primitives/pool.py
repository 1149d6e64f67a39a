"""The primitive pool: :class:`PrimitiveSet`, the shared base of every pooled kind, and the checks they share.

A set of ``n`` primitives creates ``n`` objects (times the parts of one primitive) once; every object of a kind
links the kind's shared unit mesh and the shared material, its pose is keyed location + quaternion + scale, its
colour ``obj.color`` and its visibility ``hide_render`` / ``hide_viewport``. Per-frame calls are queued
(:mod:`.pending`) and merged into the F-curves in bulk (:mod:`.keys`); bulk calls write them at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

import apollo_blender_core.blender.primitives.pending as pending
from apollo_blender_core.blender import compat
from apollo_blender_core.blender.animation import keyframe_channel, keyframe_visibility
from apollo_blender_core.blender.materials import MESH_COLORS_PROPERTY, assign_shared_material
from apollo_blender_core.blender.mesh import cached_mesh
from apollo_blender_core.blender.primitives.keys import merge_keys
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.transforms import continuous_quaternions
from apollo_blender_core.planning.primitives import (
    InstancePoses,
    redundant_key_mask,
    unit_primitive,
    visibility_runs,
)

FloatArray = NDArray[np.float64]

PRIMITIVE_PROPERTY = "apollo_primitive"
"""Custom property on every pooled object: the name of its set."""
SLOT_PROPERTY = "apollo_slot"
"""Custom property on every pooled object: its index in the set."""
DEFAULT_COLOR = (0.2, 0.2, 0.2, 1.0)
_CHANNELS = (("location", 3), ("rotation_quaternion", 4), ("scale", 3), ("color", 4), ("hide_render", 1),
             ("hide_viewport", 1))


def unit_mesh(kind: str) -> Any:
    """The shared unit mesh of one primitive kind (built once per file, flat/smooth faces as designed)."""

    def build() -> Any:
        from apollo_blender_core.model.meshes import MeshData

        unit = unit_primitive(kind)
        return MeshData(vertices=unit.vertices, faces=unit.faces)

    mesh = cached_mesh(f"apollo_primitive/{kind}", build, f"apollo_unit_{kind}")
    if not mesh.get("apollo_smooth_set"):
        mesh.polygons.foreach_set("use_smooth", unit_primitive(kind).smooth)
        mesh["apollo_smooth_set"] = 1
        mesh.update()
    return mesh


def checked_rgba(color: ArrayLike | None, alpha: float | None, default: ArrayLike, what: str) -> FloatArray:
    rgba = np.array(default, dtype=np.float64)
    if color is not None:
        given = np.asarray(color, dtype=np.float64).reshape(-1)
        if given.size not in (3, 4) or not np.all(np.isfinite(given)):
            raise ReplayError(f"{what}: colour must be 3 or 4 numbers (linear RGB[A] in 0..1), got {color!r}")
        rgba[: given.size] = given
    if alpha is not None:
        if not 0.0 <= float(alpha) <= 1.0:
            raise ReplayError(f"{what}: alpha must be within 0..1, got {alpha!r}")
        rgba[3] = float(alpha)
    return rgba


def checked_vector(value: ArrayLike, size: int, name: str, owner: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.size != size or not np.isfinite(array).all():  # the method: np.all's dispatch costs more here
        raise ReplayError(f"{owner}: {name} must be {size} finite numbers, got {value!r}")
    return array


def checked_length(value: float, name: str, owner: str) -> float:
    number = float(value)
    if not np.isfinite(number) or number < 0:
        raise ReplayError(f"{owner}: {name} must be finite and >= 0 metres, got {value!r}")
    return number


def new_collection(name: str, parent: Any | None) -> Any:
    collection = bpy.data.collections.new(name)
    (parent or bpy.context.scene.collection).children.link(collection)
    return collection


class PrimitiveSet:
    """A pool of ``n`` primitives of one kind; subclasses add the kind's own convenience methods.

    Attributes:
        objects: ``objects[i][p]`` is part ``p`` of primitive ``i`` (one part for most kinds).
        collection: the collection holding the set.
    """

    parts: tuple[str, ...] = ("cube",)
    default_name = "PrimitiveSet"

    def __init__(
        self,
        n: int,
        *,
        name: str | None = None,
        color: ArrayLike | None = None,
        collection: Any | None = None,
        collection_name: str | None = None,
        default_color: ArrayLike | None = None,
        material_type: str | None = None,
        linked_material_for_each_line: bool = True,
    ) -> None:
        """Create the pool.

        Args:
            n: number of primitives (the most shown on any one frame).
            name: name of the set's collection (default ``LineSet``, ``CubeSet``, ...; made unique by Blender).
            color: default linear RGB(A) colour.
            collection: parent collection (default: the scene's).
            collection_name, default_color: the original toolbox's names for ``name`` and ``color``.
            material_type, linked_material_for_each_line: accepted for the original toolbox's listings and
                ignored: every primitive uses the shared material with its colour on the object.
        """
        if int(n) != n or n < 1:
            raise ReplayError(f"{type(self).__name__}: the number of primitives must be a positive integer, got {n!r}")
        self.n = int(n)
        chosen = color if color is not None else default_color
        self.default_color = checked_rgba(chosen, None, DEFAULT_COLOR, f"{type(self).__name__} default colour")
        self.collection = new_collection(name or collection_name or self.default_name, collection)
        self.name: str = self.collection.name
        meshes = [unit_mesh(kind) for kind in self.parts]
        self.objects: list[list[Any]] = []
        for slot in range(self.n):
            row = []
            for part, mesh in enumerate(meshes):
                suffix = f".{part}" if len(self.parts) > 1 else ""
                obj = bpy.data.objects.new(f"{self.name}.{slot:03d}{suffix}", mesh)
                obj.rotation_mode = "QUATERNION"
                obj.color = [float(c) for c in self._part_color(part, self.default_color)]
                obj[MESH_COLORS_PROPERTY] = 0.0
                obj[PRIMITIVE_PROPERTY] = self.name
                obj[SLOT_PROPERTY] = slot
                obj.hide_render = True
                obj.hide_viewport = True
                self.collection.objects.link(obj)
                # Every channel's F-curve exists from the start: queued keys written later (even from inside a
                # frame-change handler) then change only key data, never the dependency graph's relations.
                for path, size in _CHANNELS:
                    for index in range(size):
                        compat.fcurve_for(obj, path, index)
                row.append(obj)
            self.objects.append(row)
        assign_shared_material(meshes[0])
        self._next_free: dict[int, int] = {}
        self._shown: list[set[int]] = [set() for _ in range(self.n)]
        self._pending: dict[int, dict[int, FloatArray]] = {}

    def __len__(self) -> int:
        return self.n

    def _part_color(self, part: int, rgba: FloatArray) -> FloatArray:
        """Colour of part ``part`` when the primitive's colour is ``rgba`` (triads override it per axis)."""
        return rgba

    # --- per-frame path ----------------------------------------------------------------------------------------

    def _take_slot(self, frame: int) -> int:
        if int(frame) != frame:
            raise ReplayError(f"{self.name}: frame must be a whole number, got {frame!r}")
        frame = int(frame)
        slot = self._next_free.get(frame, 0)
        if slot >= self.n:
            raise ReplayError(
                f"{self.name}: all {self.n} primitives are already used at frame {frame}; create the set with more "
                f"(e.g. {type(self).__name__}({2 * self.n}))"
            )
        self._next_free[frame] = slot + 1
        return slot

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        """Poses ``(k, ...)`` of every part from queued raw arguments ``raw (k, m)`` (subclasses, vectorised)."""
        raise NotImplementedError

    def _show_at_frame(self, slot: int, frame: int, raw: Sequence[Any], rgba: FloatArray) -> None:
        """Queue primitive ``slot`` at ``frame``, shown on exactly that frame; ``raw`` are the call's checked
        arguments, turned into poses in bulk by :meth:`flush`.

        Per-frame calls are collected and written in bulk by :meth:`flush`, which runs by itself before a frame
        change, a render or a save (Blender handlers, :mod:`.pending`), and at the start of every bulk call.
        """
        row = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1) for v in raw] + [rgba])
        self._pending.setdefault(slot, {})[frame] = row
        self._shown[slot].add(frame)
        pending.add(self)

    def _place_at_frame(self, frame: int, raw: Sequence[Any], color: ArrayLike | None, alpha: float | None,
                        what: str) -> int:
        """The paper's per-frame calls: colour checked, the next free slot of ``frame`` taken and queued."""
        rgba = checked_rgba(color, alpha, self.default_color, f"{self.name} {what}")
        slot = self._take_slot(frame)
        self._show_at_frame(slot, int(frame), raw, rgba)
        return slot

    def flush(self) -> None:
        """Write the queued per-frame calls into the F-curves (merged with the keys already there)."""
        queued, self._pending = self._pending, {}
        pending.discard(self)
        for slot, rows in queued.items():
            frames = np.array(sorted(rows), dtype=np.float64)
            table = np.stack([rows[int(f)] for f in frames])  # (k, m + 4): raw arguments, then RGBA
            poses = self._poses_from_raw(table[:, :-4])
            rgba = table[:, -4:]
            shown = self._shown[slot]
            hide_frames = sorted({g for f in rows for g in (f - 1, f + 1)} - shown)
            vis_frames = np.array(sorted(rows) + hide_frames, dtype=np.float64)
            vis_hidden = np.array([0.0] * len(rows) + [1.0] * len(hide_frames))
            order = np.argsort(vis_frames)
            for part, obj in enumerate(self.objects[slot]):
                pose = poses[part]
                merge_keys(obj, "location", frames, pose.location.reshape(-1, 3), "LINEAR")
                merge_keys(obj, "rotation_quaternion", frames, pose.rotation_wxyz.reshape(-1, 4), "LINEAR",
                           continuous=True)
                merge_keys(obj, "scale", frames, pose.scale.reshape(-1, 3), "LINEAR")
                merge_keys(obj, "color", frames, self._part_color(part, rgba), "LINEAR")
                for path in ("hide_render", "hide_viewport"):
                    merge_keys(obj, path, vis_frames[order], vis_hidden[order, None], "CONSTANT")

    # --- bulk path ---------------------------------------------------------------------------------------------

    def set_instances(
        self,
        frames: ArrayLike,
        poses: Sequence[InstancePoses],
        *,
        colors: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Key every primitive over many frames at once (the generic bulk call behind ``set_lines`` & co.).

        Args:
            frames: ``(F,)`` increasing frame numbers.
            poses: one :class:`InstancePoses` per part, each with arrays of shape ``(F, N, 3|4|3)``, ``N <= n``;
                primitive ``i`` takes item ``i``.
            colors: linear RGBA ``(4,)``, ``(N, 4)`` or ``(F, N, 4)`` (RGB accepted); default: the set's colour.
            visible: ``(F, N)`` booleans; default all visible. A primitive keeps its state until the next frame.
            hide_outside: hide every keyed primitive before ``frames[0]`` and after ``frames[-1]``.
        """
        self.flush()
        frames_arr = np.asarray(frames, dtype=np.float64).reshape(-1)
        if len(poses) != len(self.parts):
            raise ReplayError(f"{self.name}: expected {len(self.parts)} pose arrays (one per part), got {len(poses)}")
        if frames_arr.size == 0:
            raise ReplayError(f"{self.name}: no frames given")
        if np.any(np.diff(frames_arr) <= 0):
            raise ReplayError(f"{self.name}: frames must be strictly increasing, got {frames_arr[:8].tolist()}...")
        shape = np.shape(poses[0].location)
        if len(shape) != 3 or shape[0] != frames_arr.size or shape[2] != 3:
            raise ReplayError(
                f"{self.name}: poses must be (F, N, 3) with F = {frames_arr.size} frames, got location {shape}"
            )
        n_items = shape[1]
        if n_items > self.n:
            raise ReplayError(
                f"{self.name}: {n_items} primitives per frame requested but the set holds {self.n}; create it with "
                f"{type(self).__name__}({n_items})"
            )
        F = frames_arr.size
        vis = np.ones((F, n_items), dtype=bool) if visible is None else np.asarray(visible, dtype=bool)
        if vis.shape != (F, n_items):
            raise ReplayError(f"{self.name}: visible must be (F, N) = {(F, n_items)}, got {vis.shape}")
        rgba = self._bulk_colors(colors, F, n_items)
        rotations = [continuous_quaternions(np.asarray(p.rotation_wxyz, dtype=np.float64), axis=0) for p in poses]
        for slot in range(n_items):
            shown = vis[:, slot]
            key_frames, key_visible = visibility_runs(frames_arr, shown)
            if hide_outside:
                key_frames = np.concatenate([[frames_arr[0] - 1.0], key_frames, [frames_arr[-1] + 1.0]])
                key_visible = np.concatenate([[False], key_visible, [False]])
            for part, obj in enumerate(self.objects[slot]):
                keyframe_visibility(obj, key_frames, key_visible)
                if not np.any(shown):
                    continue
                f_shown = frames_arr[shown]
                channels = (
                    ("location", np.asarray(poses[part].location, dtype=np.float64)[shown, slot]),
                    ("rotation_quaternion", rotations[part][shown, slot]),
                    ("scale", np.asarray(poses[part].scale, dtype=np.float64)[shown, slot]),
                    ("color", self._part_color(part, np.asarray(rgba[shown, slot]))),
                )
                for path, values in channels:
                    keep = redundant_key_mask(values)
                    for index in range(values.shape[1]):
                        keyframe_channel(obj, path, index, f_shown[keep], values[keep, index])
            self._shown[slot].update(int(f) for f in frames_arr[shown] if float(f).is_integer())
        for f in frames_arr:
            if float(f).is_integer():
                self._next_free[int(f)] = max(self._next_free.get(int(f), 0), n_items)

    def _bulk_colors(self, colors: ArrayLike | None, F: int, N: int) -> FloatArray:
        if colors is None:
            return np.broadcast_to(self.default_color, (F, N, 4))
        c = np.asarray(colors, dtype=np.float64)
        if c.shape[-1] == 3:
            c = np.concatenate([c, np.ones((*c.shape[:-1], 1))], axis=-1)
        try:
            out = np.broadcast_to(c, (F, N, 4))
        except ValueError:
            raise ReplayError(
                f"{self.name}: colors must be (4,), (N, 4) or (F, N, 4) linear RGBA, got shape {np.shape(colors)}"
            ) from None
        if not np.all(np.isfinite(out)):
            raise ReplayError(f"{self.name}: colors contain NaN or inf")
        return out

    def visible_at(self, frame: int) -> list[int]:
        """Indices of the primitives shown at ``frame`` (from the keys written so far)."""
        return sorted(slot for slot, shown in enumerate(self._shown) if frame in shown)

