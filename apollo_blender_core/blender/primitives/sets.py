"""The pooled mesh kinds: lines, cubes, spheres, cylinders, arrows and coordinate triads.

Each kind has the paper's per-frame call (``set_line_at_frame`` ...: the next free primitive of that frame, shown on
exactly that frame) and a bulk call taking numpy arrays (``set_lines`` ...: primitive ``i`` shows item ``i`` on every
frame where it is visible), both on :class:`~.pool.PrimitiveSet`. Lengths are metres, angles radians, colours linear
RGB(A) in 0..1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from apollo_blender_core.blender.primitives.pool import (
    FloatArray,
    PrimitiveSet,
    checked_length,
    checked_vector,
)
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.transforms import quaternion_xyzw_to_wxyz
from apollo_blender_core.planning.primitives import (
    InstancePoses,
    arrow_poses,
    box_poses,
    quaternion_wxyz_from_rpy,
    segment_poses,
    sphere_poses,
    triad_poses,
)

TRIAD_COLORS = ((0.85, 0.05, 0.05, 1.0), (0.05, 0.65, 0.05, 1.0), (0.05, 0.15, 0.85, 1.0))
"""Colours of a triad's x, y and z arrows."""


def stack_frames(values: ArrayLike, name: str, n_frames: int | None = None) -> FloatArray:
    """``values`` as a float array of shape ``(F, N, 3)``, with ``F = n_frames`` when given."""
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
        raw = [checked_vector(start, 3, "start", self.name), checked_vector(end, 3, "end", self.name),
               checked_length(radius, "radius", self.name)]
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
        s = stack_frames(starts, "starts", np.size(frames))
        e = stack_frames(ends, "ends", np.size(frames))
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
        size = checked_vector(lwh, 3, "lwh", self.name)
        if np.any(size < 0):
            raise ReplayError(f"{self.name}: lwh (edge lengths) must be >= 0 metres, got {size.tolist()}")
        raw = [checked_vector(center, 3, "center", self.name), checked_vector(rpy, 3, "rpy", self.name), size]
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
        c = stack_frames(centers, "centers", np.size(frames))
        poses = box_poses(c, np.zeros_like(c) if rpy is None else rpy, np.broadcast_to(lwh, c.shape))
        if quaternions_xyzw is not None:
            q = quaternion_xyzw_to_wxyz(np.broadcast_to(quaternions_xyzw, (*c.shape[:-1], 4)))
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
        raw = [checked_vector(center, 3, "center", self.name), radii]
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
        c = stack_frames(centers, "centers", np.size(frames))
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
        raw = [checked_vector(center, 3, "center", self.name), checked_vector(rpy, 3, "rpy", self.name),
               [radius, radius, length]]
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
        c = stack_frames(centers, "centers", np.size(frames))
        q = quaternion_xyzw_to_wxyz(np.broadcast_to(quaternions_xyzw, (*c.shape[:-1], 4)))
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
            checked_length(shaft_diameter, "shaft_diameter", self.name),
            checked_length(head_diameter, "head_diameter", self.name),
            np.nan if head_length is None else checked_length(head_length, "head_length", self.name),
        ]
        raw = [checked_vector(start, 3, "start", self.name), checked_vector(end, 3, "end", self.name), sizes]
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
        s = stack_frames(starts, "starts", np.size(frames))
        e = stack_frames(ends, "ends", np.size(frames))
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

