"""Pooled primitives: lines, cubes, spheres, cylinders, arrows, coordinate triads, text and polyline trails.

A set of ``n`` primitives creates ``n`` objects (times the parts of one primitive: an arrow is a shaft and a head)
once; showing them over ``F`` frames adds keys, never objects. Every object of a kind links one shared unit mesh
(:mod:`apollo_blender_core.planning.primitives`) and the shared material; its pose is location + quaternion +
scale, its colour ``obj.color`` (linear RGBA, alpha included), and it is visible only where its ``hide_render`` /
``hide_viewport`` keys say so.

Two ways to drive a set:

- the paper's per-frame calls, e.g. ``BlenderLineSet(n).set_line_at_frame(start, end, frame)``: each call takes
  the next free primitive of that frame and shows it on exactly that frame;
- bulk calls taking numpy arrays, e.g. ``set_lines(starts (F, N, 3), ends (F, N, 3), frames (F,))``: primitive
  ``i`` of the set shows item ``i`` on every frame where ``visible[f, i]``; its state holds until the next given
  frame, and it is hidden before the first and after the last.

Colours are linear RGB(A) in 0..1 as Blender's colour pickers give them (convert sRGB marker colours first).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.animation import keyframe_channel, keyframe_visibility
from apollo_blender_core.blender.materials import MESH_COLORS_PROPERTY, assign_shared_material
from apollo_blender_core.blender.mesh import cached_mesh
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.primitives import (
    InstancePoses,
    arrow_poses,
    box_poses,
    exact_frame_visibility,
    make_quaternions_continuous,
    quaternion_wxyz_from_rpy,
    quaternion_wxyz_from_xyzw,
    redundant_key_mask,
    segment_poses,
    sphere_poses,
    trail_reveal,
    triad_poses,
    unit_primitive,
    visibility_runs,
)

FloatArray = NDArray[np.float64]

PRIMITIVE_PROPERTY = "apollo_primitive"
"""Custom property on every pooled object: the name of its set."""
SLOT_PROPERTY = "apollo_slot"
"""Custom property on every pooled object: its index in the set."""
DEFAULT_COLOR = (0.2, 0.2, 0.2, 1.0)
TRIAD_COLORS = ((0.85, 0.05, 0.05, 1.0), (0.05, 0.65, 0.05, 1.0), (0.05, 0.15, 0.85, 1.0))
FACE_CAMERA_CONSTRAINT = "apollo_face_camera"
_CHANNELS = (("location", 3), ("rotation_quaternion", 4), ("scale", 3), ("color", 4), ("hide_render", 1),
             ("hide_viewport", 1))
_INTERPOLATION_CODES = {
    name: int(bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items[name].value)
    for name in ("LINEAR", "CONSTANT")
}


_PENDING: weakref.WeakSet[PrimitiveSet] = weakref.WeakSet()


def flush_primitives() -> None:
    """Write every primitive set's queued per-frame calls (run automatically before frame changes, renders and
    saves)."""
    for primitive_set in list(_PENDING):
        primitive_set.flush()


@bpy.app.handlers.persistent  # type: ignore[untyped-decorator]  # survive loading files (and factory resets)
def _flush_handler(*_args: Any) -> None:
    if _PENDING:
        flush_primitives()


_flush_handler.apollo_flush = True  # type: ignore[attr-defined]


def _install_handlers() -> None:
    for handlers in (bpy.app.handlers.frame_change_pre, bpy.app.handlers.render_init, bpy.app.handlers.save_pre):
        for existing in list(handlers):
            if getattr(existing, "apollo_flush", False):
                handlers.remove(existing)
        handlers.append(_flush_handler)


_install_handlers()


def _merge_keys(obj: Any, path: str, frames: FloatArray, values: FloatArray, interpolation: str, *,
                continuous: bool = False) -> None:
    """Add keys ``values (k, c)`` at ``frames (k,)`` to ``obj.<path>[0..c-1]``, replacing keys on the same frames
    and keeping all others. With ``continuous`` (quaternions) signs are fixed over the whole merged track."""
    code = _INTERPOLATION_CODES[interpolation]
    curves = [compat.fcurve_for(obj, path, index) for index in range(values.shape[1])]
    old = [_read_keys(curve) for curve in curves]
    if continuous and all(np.array_equal(o[0], old[0][0]) for o in old):
        keep = ~np.isin(old[0][0], frames)
        all_frames = np.concatenate([old[0][0][keep], frames])
        block = np.concatenate([np.stack([o[1][keep] for o in old], axis=1), values], axis=0)
        codes = np.concatenate([old[0][2][keep], np.full(len(frames), code, np.int32)])
        order = np.argsort(all_frames, kind="stable")
        block = make_quaternions_continuous(block[order], axis=0)
        for index, curve in enumerate(curves):
            _write_keys(curve, all_frames[order], block[:, index], codes[order])
        return
    for index, (curve, (old_frames, old_values, old_codes)) in enumerate(zip(curves, old, strict=True)):
        keep = ~np.isin(old_frames, frames)
        all_frames = np.concatenate([old_frames[keep], frames])
        all_values = np.concatenate([old_values[keep], values[:, index]])
        codes = np.concatenate([old_codes[keep], np.full(len(frames), code, np.int32)])
        order = np.argsort(all_frames, kind="stable")
        _write_keys(curve, all_frames[order], all_values[order], codes[order])


def _read_keys(fcurve: Any) -> tuple[FloatArray, FloatArray, NDArray[np.int32]]:
    points = fcurve.keyframe_points
    n = len(points)
    co = np.empty(2 * n, dtype=np.float32)
    codes = np.empty(n, dtype=np.int32)
    if n:
        points.foreach_get("co", co)
        points.foreach_get("interpolation", codes)
    co64 = co.reshape(n, 2).astype(np.float64)
    return co64[:, 0], co64[:, 1], codes


def _write_keys(fcurve: Any, frames: FloatArray, values: FloatArray, codes: NDArray[np.int32]) -> None:
    points = fcurve.keyframe_points
    compat.clear_keyframe_points(fcurve)
    points.add(len(frames))
    co = np.column_stack([frames, values]).astype(np.float32)
    points.foreach_set("co", co.reshape(-1))
    points.foreach_set("interpolation", np.ascontiguousarray(codes, dtype=np.int32))
    fcurve.update()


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


def _rgba(color: ArrayLike | None, alpha: float | None, default: ArrayLike, what: str) -> FloatArray:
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


def _vec(value: ArrayLike, size: int, name: str, owner: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.size != size or not np.isfinite(array).all():  # the method: np.all's dispatch costs more here
        raise ReplayError(f"{owner}: {name} must be {size} finite numbers, got {value!r}")
    return array


def _length(value: float, name: str, owner: str) -> float:
    number = float(value)
    if not np.isfinite(number) or number < 0:
        raise ReplayError(f"{owner}: {name} must be finite and >= 0 metres, got {value!r}")
    return number


def _new_collection(name: str, parent: Any | None) -> Any:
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
        self.default_color = _rgba(chosen, None, DEFAULT_COLOR, f"{type(self).__name__} default colour")
        self.collection = _new_collection(name or collection_name or self.default_name, collection)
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
        change, a render or a save (Blender handlers), and at the start of every bulk call.
        """
        row = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1) for v in raw] + [rgba])
        self._pending.setdefault(slot, {})[frame] = row
        self._shown[slot].add(frame)
        _PENDING.add(self)

    def _place_at_frame(self, frame: int, raw: Sequence[Any], color: ArrayLike | None, alpha: float | None,
                        what: str) -> int:
        """The paper's per-frame calls: colour checked, the next free slot of ``frame`` taken and queued."""
        rgba = _rgba(color, alpha, self.default_color, f"{self.name} {what}")
        slot = self._take_slot(frame)
        self._show_at_frame(slot, int(frame), raw, rgba)
        return slot

    def flush(self) -> None:
        """Write the queued per-frame calls into the F-curves (merged with the keys already there)."""
        pending, self._pending = self._pending, {}
        _PENDING.discard(self)
        for slot, rows in pending.items():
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
                _merge_keys(obj, "location", frames, pose.location.reshape(-1, 3), "LINEAR")
                _merge_keys(obj, "rotation_quaternion", frames, pose.rotation_wxyz.reshape(-1, 4), "LINEAR",
                            continuous=True)
                _merge_keys(obj, "scale", frames, pose.scale.reshape(-1, 3), "LINEAR")
                _merge_keys(obj, "color", frames, self._part_color(part, rgba), "LINEAR")
                for path in ("hide_render", "hide_viewport"):
                    _merge_keys(obj, path, vis_frames[order], vis_hidden[order, None], "CONSTANT")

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
        rotations = [make_quaternions_continuous(np.asarray(p.rotation_wxyz, dtype=np.float64), axis=0) for p in poses]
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


def _stack_frames(values: ArrayLike, name: str, n_frames: int | None = None) -> FloatArray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 3 or array.shape[-1] != 3:
        raise ReplayError(f"{name} must have shape (F, N, 3) (frames, items, xyz), got {array.shape}")
    if n_frames is not None and array.shape[0] != n_frames:
        raise ReplayError(f"{name} has {array.shape[0]} frames but frames has {n_frames}")
    return array


class BlenderLineSet(PrimitiveSet):
    """``n`` pooled lines (thin cylinders between two points)."""

    parts = ("cylinder",)
    default_name = "LineSet"

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        return [segment_poses(raw[:, 0:3], raw[:, 3:6], raw[:, 6])]

    def set_line_at_frame(
        self,
        start: ArrayLike,
        end: ArrayLike,
        frame: int,
        radius: float = 0.01,
        color: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> int:
        """Show the next free line of ``frame`` from ``start`` to ``end`` (metres) on that frame; returns its index."""
        raw = [_vec(start, 3, "start", self.name), _vec(end, 3, "end", self.name), _length(radius, "radius", self.name)]
        return self._place_at_frame(frame, raw, color, alpha, "line")

    def set_lines(
        self,
        starts: ArrayLike,
        ends: ArrayLike,
        frames: ArrayLike,
        *,
        radius: ArrayLike = 0.01,
        colors: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Bulk: ``starts``, ``ends`` ``(F, N, 3)`` metres at ``frames (F,)``; ``radius`` scalar or ``(F, N)``."""
        s = _stack_frames(starts, "starts", np.size(frames))
        e = _stack_frames(ends, "ends", np.size(frames))
        self.set_instances(frames, [segment_poses(s, e, radius)], colors=colors, visible=visible,
                           hide_outside=hide_outside)


class BlenderCubeSet(PrimitiveSet):
    """``n`` pooled boxes."""

    parts = ("cube",)
    default_name = "CubeSet"

    def __init__(self, n: int, *, wireframe: bool = False, wireframe_thickness: float = 0.01, **kwargs: Any) -> None:
        """``BlenderCubeSet(n, wireframe=True)`` draws only the edges (a Wireframe modifier, ``wireframe_thickness``
        metres thick in the unit cube, so it scales with each box); other arguments as :class:`PrimitiveSet`."""
        super().__init__(n, **kwargs)
        if wireframe:
            if wireframe_thickness <= 0:
                raise ReplayError(f"{self.name}: wireframe_thickness must be > 0, got {wireframe_thickness}")
            for row in self.objects:
                modifier = row[0].modifiers.new("apollo_wireframe", "WIREFRAME")
                modifier.thickness = float(wireframe_thickness)
                modifier.use_even_offset = False

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        return [box_poses(raw[:, 0:3], raw[:, 3:6], raw[:, 6:9])]

    def set_cube_at_frame(
        self,
        center: ArrayLike,
        rpy: ArrayLike,
        lwh: ArrayLike,
        frame: int,
        color: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> int:
        """Show the next free cube of ``frame``: centre (m), roll-pitch-yaw (rad), edge lengths ``lwh`` (m)."""
        size = _vec(lwh, 3, "lwh", self.name)
        if np.any(size < 0):
            raise ReplayError(f"{self.name}: lwh (edge lengths) must be >= 0 metres, got {size.tolist()}")
        raw = [_vec(center, 3, "center", self.name), _vec(rpy, 3, "rpy", self.name), size]
        return self._place_at_frame(frame, raw, color, alpha, "cube")

    def set_cubes(
        self,
        centers: ArrayLike,
        frames: ArrayLike,
        *,
        lwh: ArrayLike = (0.1, 0.1, 0.1),
        rpy: ArrayLike | None = None,
        quaternions_xyzw: ArrayLike | None = None,
        colors: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Bulk: ``centers (F, N, 3)``; orientation from ``rpy`` or ROS ``quaternions_xyzw`` ``(F, N, 3|4)``."""
        c = _stack_frames(centers, "centers", np.size(frames))
        poses = box_poses(c, np.zeros_like(c) if rpy is None else rpy, np.broadcast_to(lwh, c.shape))
        if quaternions_xyzw is not None:
            q = quaternion_wxyz_from_xyzw(np.broadcast_to(quaternions_xyzw, (*c.shape[:-1], 4)))
            poses = InstancePoses(poses.location, q, poses.scale)
        self.set_instances(frames, [poses], colors=colors, visible=visible, hide_outside=hide_outside)


class BlenderSphereSet(PrimitiveSet):
    """``n`` pooled spheres (or ellipsoids, with three radii)."""

    parts = ("sphere",)
    default_name = "SphereSet"

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        return [sphere_poses(raw[:, 0:3], raw[:, 3:6])]

    def set_sphere_at_frame(
        self,
        center: ArrayLike,
        frame: int,
        radius: ArrayLike = 0.05,
        color: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> int:
        """Show the next free sphere of ``frame`` at ``center`` (m) with ``radius`` (m, or three radii)."""
        radii = np.broadcast_to(np.asarray(radius, dtype=np.float64).reshape(-1), 3) if np.size(radius) in (1, 3) \
            else None
        if radii is None or not np.all(np.isfinite(radii)) or np.any(radii < 0):
            raise ReplayError(f"{self.name}: radius must be one or three numbers >= 0 (metres), got {radius!r}")
        raw = [_vec(center, 3, "center", self.name), radii]
        return self._place_at_frame(frame, raw, color, alpha, "sphere")

    def set_spheres(
        self,
        centers: ArrayLike,
        frames: ArrayLike,
        *,
        radius: ArrayLike = 0.05,
        colors: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Bulk: ``centers (F, N, 3)``; ``radius`` scalar, ``(F, N)`` or ``(F, N, 3)``."""
        c = _stack_frames(centers, "centers", np.size(frames))
        self.set_instances(frames, [sphere_poses(c, radius)], colors=colors, visible=visible,
                           hide_outside=hide_outside)


class BlenderCylinderSet(PrimitiveSet):
    """``n`` pooled cylinders (axis along their local z, centred)."""

    parts = ("cylinder",)
    default_name = "CylinderSet"

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        return [InstancePoses(raw[:, 0:3], quaternion_wxyz_from_rpy(raw[:, 3:6]), raw[:, 6:9])]

    def set_cylinder_at_frame(
        self,
        center: ArrayLike,
        rpy: ArrayLike,
        radius: float,
        length: float,
        frame: int,
        color: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> int:
        """Show the next free cylinder of ``frame``: centre (m), rpy (rad) of its axis frame, radius, length (m)."""
        if radius < 0 or length < 0:
            raise ReplayError(f"{self.name}: radius and length must be >= 0 metres, got {radius}, {length}")
        raw = [_vec(center, 3, "center", self.name), _vec(rpy, 3, "rpy", self.name), [radius, radius, length]]
        return self._place_at_frame(frame, raw, color, alpha, "cylinder")

    def set_cylinders(
        self,
        centers: ArrayLike,
        frames: ArrayLike,
        *,
        scale: ArrayLike,
        quaternions_xyzw: ArrayLike = (0.0, 0.0, 0.0, 1.0),
        colors: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Bulk: ``centers (F, N, 3)``, ``scale (F, N, 3)`` = (radius x, radius y, length) m, ROS quaternions."""
        c = _stack_frames(centers, "centers", np.size(frames))
        q = quaternion_wxyz_from_xyzw(np.broadcast_to(quaternions_xyzw, (*c.shape[:-1], 4)))
        s = np.array(np.broadcast_to(np.asarray(scale, dtype=np.float64), c.shape))
        self.set_instances(frames, [InstancePoses(c, q, s)], colors=colors, visible=visible,
                           hide_outside=hide_outside)


class BlenderArrowSet(PrimitiveSet):
    """``n`` pooled arrows, each a cylinder shaft and a cone head (so head size is free of the length)."""

    parts = ("cylinder", "cone")
    default_name = "ArrowSet"

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        length = np.linalg.norm(raw[:, 3:6] - raw[:, 0:3], axis=1)
        head = np.where(np.isnan(raw[:, 8]), 0.23 * length, raw[:, 8])
        arrow = arrow_poses(raw[:, 0:3], raw[:, 3:6], raw[:, 6], raw[:, 7], head)
        return [arrow.shaft, arrow.head]

    def set_arrow_at_frame(
        self,
        start: ArrayLike,
        end: ArrayLike,
        frame: int,
        shaft_diameter: float = 0.02,
        head_diameter: float = 0.04,
        head_length: float | None = None,
        color: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> int:
        """Show the next free arrow of ``frame`` from ``start`` to ``end`` (m); head length defaults to 23 %."""
        sizes = [
            _length(shaft_diameter, "shaft_diameter", self.name),
            _length(head_diameter, "head_diameter", self.name),
            np.nan if head_length is None else _length(head_length, "head_length", self.name),
        ]
        raw = [_vec(start, 3, "start", self.name), _vec(end, 3, "end", self.name), sizes]
        return self._place_at_frame(frame, raw, color, alpha, "arrow")

    def set_arrows(
        self,
        starts: ArrayLike,
        ends: ArrayLike,
        frames: ArrayLike,
        *,
        shaft_diameter: ArrayLike = 0.02,
        head_diameter: ArrayLike = 0.04,
        head_length: ArrayLike | None = None,
        colors: ArrayLike | None = None,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Bulk: ``starts``, ``ends`` ``(F, N, 3)``; diameters and head length scalar or ``(F, N)`` metres."""
        s = _stack_frames(starts, "starts", np.size(frames))
        e = _stack_frames(ends, "ends", np.size(frames))
        arrow = arrow_poses(s, e, shaft_diameter, head_diameter, head_length)
        self.set_instances(frames, [arrow.shaft, arrow.head], colors=colors, visible=visible,
                           hide_outside=hide_outside)


class BlenderTriadSet(PrimitiveSet):
    """``n`` pooled coordinate frames: three arrows, x red, y green, z blue."""

    parts = ("arrow", "arrow", "arrow")
    default_name = "TriadSet"

    def __init__(self, n: int, *, name: str | None = None, alpha: float = 1.0, collection: Any | None = None) -> None:
        super().__init__(n, name=name, color=(1.0, 1.0, 1.0, alpha), collection=collection)

    def _part_color(self, part: int, rgba: FloatArray) -> FloatArray:
        out = np.array(rgba, dtype=np.float64)
        out[..., :3] = TRIAD_COLORS[part][:3]
        return out

    def _poses_from_raw(self, raw: FloatArray) -> list[InstancePoses]:
        poses = triad_poses(raw[:, :16].reshape(-1, 4, 4), 1.0)
        size = raw[:, 16:17]
        return [InstancePoses(poses.location[:, p], poses.rotation_wxyz[:, p], poses.scale[:, p] * size)
                for p in range(3)]

    def set_triad_at_frame(self, T_world_frame: ArrayLike, frame: int, size: float = 0.1,
                           alpha: float | None = None) -> int:
        """Show the next free triad of ``frame`` at the pose ``T_world_frame (4, 4)``, axes ``size`` metres long."""
        T = np.asarray(T_world_frame, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ReplayError(f"{self.name}: T_world_frame must be a finite (4, 4) transform, got shape {T.shape}")
        if size <= 0:
            raise ReplayError(f"{self.name}: triad size must be > 0 metres, got {size}")
        return self._place_at_frame(frame, [T, [size]], None, alpha, "triad")

    def set_triads(
        self,
        T_world_frames: ArrayLike,
        frames: ArrayLike,
        *,
        size: float = 0.1,
        visible: ArrayLike | None = None,
        hide_outside: bool = True,
    ) -> None:
        """Bulk: poses ``T_world_frames (F, N, 4, 4)`` at ``frames (F,)``."""
        T = np.asarray(T_world_frames, dtype=np.float64)
        if T.ndim != 4 or T.shape[0] != np.size(frames):
            raise ReplayError(f"{self.name}: T_world_frames must be (F, N, 4, 4) with F = len(frames), got {T.shape}")
        poses = triad_poses(T, size)
        parts = [
            InstancePoses(poses.location[:, :, p], poses.rotation_wxyz[:, :, p], poses.scale[:, :, p])
            for p in range(3)
        ]
        self.set_instances(frames, parts, visible=visible, hide_outside=hide_outside)


class BlenderTextSet:
    """Text labels. A text object's string cannot be animated, so one object exists per distinct string and
    primitive in use at once (strings shown again reuse their objects, which share one curve datablock).

    With ``face_camera`` (the default) each label copies the rotation of the scene camera, like RViz's
    TEXT_VIEW_FACING; :func:`apollo_blender_core.blender.scene.frame_camera` re-targets them to a new camera.
    """

    def __init__(self, *, name: str = "TextSet", color: ArrayLike = (0.05, 0.05, 0.05, 1.0),
                 face_camera: bool = True, collection: Any | None = None) -> None:
        self.default_color = _rgba(color, None, DEFAULT_COLOR, f"{name} default colour")
        self.collection = _new_collection(name, collection)
        self.name: str = self.collection.name
        self.face_camera = face_camera
        self._curves: dict[str, Any] = {}
        self._objects: dict[str, list[Any]] = {}
        self._used: dict[tuple[str, int], int] = {}
        self._shown: dict[str, set[int]] = {}

    @property
    def objects(self) -> list[Any]:
        """Every text object of the set."""
        return [obj for objs in self._objects.values() for obj in objs]

    def _curve(self, text: str) -> Any:
        curve = self._curves.get(text)
        if curve is None:
            curve = bpy.data.curves.new(f"{self.name}_text", "FONT")
            curve.body = text
            curve.align_x = "CENTER"
            curve.align_y = "CENTER"
            curve.materials.append(assign_shared_material_to_curve())
            self._curves[text] = curve
        return curve

    def _object_for(self, text: str, frame: int) -> Any:
        index = self._used.get((text, frame), 0)
        self._used[(text, frame)] = index + 1
        objs = self._objects.setdefault(text, [])
        if index < len(objs):
            return objs[index]
        obj = bpy.data.objects.new(f"{self.name}.{len(self.objects):03d}", self._curve(text))
        obj.rotation_mode = "QUATERNION"
        obj[PRIMITIVE_PROPERTY] = self.name
        obj[MESH_COLORS_PROPERTY] = 0.0
        obj["apollo_text"] = text
        obj.hide_render = True
        obj.hide_viewport = True
        if self.face_camera:
            constraint = obj.constraints.new("COPY_ROTATION")
            constraint.name = FACE_CAMERA_CONSTRAINT
            constraint.target = bpy.context.scene.camera
        self.collection.objects.link(obj)
        objs.append(obj)
        self._shown[obj.name] = set()
        return obj

    def set_text_at_frame(self, text: str, position: ArrayLike, frame: int, size: float = 0.1,
                          color: ArrayLike | None = None, alpha: float | None = None) -> Any:
        """Show ``text`` centred at ``position`` (m) on exactly ``frame``; ``size`` is the font size in metres."""
        if not isinstance(text, str) or not text:
            raise ReplayError(f"{self.name}: text must be a non-empty string, got {text!r}")
        if size <= 0:
            raise ReplayError(f"{self.name}: text size must be > 0 metres, got {size}")
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        if p.size != 3:
            raise ReplayError(f"{self.name}: position must be 3 numbers (metres), got {position!r}")
        frame = int(frame)
        obj = self._object_for(text, frame)
        rgba = _rgba(color, alpha, self.default_color, f"{self.name} text")
        shown = self._shown[obj.name]
        shown.add(frame)
        for index in range(3):
            keyframe_channel(obj, "location", index, [frame], [p[index]])
            keyframe_channel(obj, "scale", index, [frame], [size])
        for index in range(4):
            keyframe_channel(obj, "color", index, [frame], [rgba[index]])
        key_frames, key_visible = exact_frame_visibility(sorted(shown))
        keyframe_visibility(obj, key_frames, key_visible)
        return obj


def assign_shared_material_to_curve() -> Any:
    """The shared material (for curve datablocks, which hold their own material slots)."""
    from apollo_blender_core.blender.materials import shared_material

    return shared_material()


class BlenderTrail:
    """A polyline drawn as a tube that grows along its points over time (one curve object per trail).

    ``points (T, 3)`` metres; with ``frames (T,)`` the tube reaches point ``k`` at ``frames[k]`` (keyed bevel end
    factor), without them it is drawn whole.
    """

    def __init__(self, points: ArrayLike, frames: ArrayLike | None = None, *, radius: float = 0.005,
                 color: ArrayLike = (0.9, 0.35, 0.05, 1.0), name: str = "Trail", collection: Any | None = None) -> None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ReplayError(f"{name}: points must have shape (T, 3) with T >= 2 (metres), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ReplayError(f"{name}: points contain NaN or inf")
        if radius <= 0:
            raise ReplayError(f"{name}: radius must be > 0 metres, got {radius}")
        curve = bpy.data.curves.new(name, "CURVE")
        curve.dimensions = "3D"
        curve.bevel_depth = float(radius)
        curve.bevel_resolution = 3
        curve.use_fill_caps = True
        curve.bevel_factor_mapping_end = "RESOLUTION"
        spline = curve.splines.new("POLY")
        spline.points.add(len(pts) - 1)
        co = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
        spline.points.foreach_set("co", co.astype(np.float32).reshape(-1))
        curve.materials.append(assign_shared_material_to_curve())
        self.curve = curve
        self.object = bpy.data.objects.new(name, curve)
        self.object.color = [float(c) for c in _rgba(color, None, DEFAULT_COLOR, f"{name} colour")]
        self.object[PRIMITIVE_PROPERTY] = name
        self.object[MESH_COLORS_PROPERTY] = 0.0
        (collection or bpy.context.scene.collection).objects.link(self.object)
        self.points = pts
        if frames is not None:
            key_frames, factors = trail_reveal(frames, len(pts))
            keyframe_channel(curve, "bevel_factor_end", 0, key_frames, factors)
