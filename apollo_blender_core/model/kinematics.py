"""Batched forward kinematics and geometric Jacobians (inverse kinematics: :mod:`apollo_blender_core.model.ik`).

:class:`KinematicTree` precomputes, per joint, everything that does not depend on ``q``: the source DoF, the
mimic multiplier and offset (mimic-of-mimic chains folded into one affine map), and the constant matrices of
``origin @ motion(value)``. For a single-DoF joint with unit axis ``a`` (skew matrix ``K``) the motion is
``I + sin(v) K + (1 - cos(v)) K^2`` (revolute) or a translation ``v a`` (prismatic), so the local transform is
``origin + sin(v) (origin K) + (1 - cos(v)) (origin K^2) + v (origin a)``: three multiply-adds over the batch,
with no per-joint matrix product. Poses are then composed in topological order, numpy over the batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from apollo_blender_core.errors import KinematicsError
from apollo_blender_core.model.elements import FloatArray, Joint
from apollo_blender_core.model.transforms import rpy_to_matrix, skew

__all__ = ["KinematicModel", "KinematicTree", "planar_basis"]

_FIXED, _REVOLUTE, _PRISMATIC, _FLOATING, _PLANAR = range(5)
_TYPE_CODES = {
    "fixed": _FIXED, "revolute": _REVOLUTE, "continuous": _REVOLUTE, "prismatic": _PRISMATIC,
    "floating": _FLOATING, "planar": _PLANAR,
}
# Pose-workspace entries (links x configurations) per block of batched FK: keeps the workspace in cache.
_BLOCK_ENTRIES = 32768
# Up to this many configurations FK uses one (N, n_joints, 4, 4) array of local transforms (fewest numpy calls);
# above it, link-major blocks whose matmuls run over contiguous stacks.
_SMALL_BATCH = 16


def planar_basis(axis: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """In-plane unit directions ``(u, v)`` of a planar joint with unit ``axis``: ``u, v, axis`` right-handed.

    ``u`` is the coordinate axis least aligned with ``axis`` (first one on ties), made orthogonal to it.
    """
    a = np.asarray(axis, dtype=np.float64)
    e = np.eye(3)[int(np.argmin(np.abs(a)))]
    u = e - (e @ a) * a
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


class KinematicModel(Protocol):
    """What :class:`KinematicTree` reads of a robot (:class:`~apollo_blender_core.model.robot.Robot` has it)."""

    @property
    def name(self) -> str: ...
    @property
    def joints(self) -> Sequence[Joint]: ...
    @property
    def link_names(self) -> Sequence[str]: ...
    @property
    def root_link(self) -> str: ...
    @property
    def dof_names(self) -> Sequence[str]: ...
    @property
    def num_dofs(self) -> int: ...
    @property
    def lower(self) -> FloatArray: ...
    @property
    def upper(self) -> FloatArray: ...

    def link_index(self, name: str) -> int: ...


class KinematicTree:
    """The kinematics of a :class:`KinematicModel` (a robot), precomputed for speed."""

    def __init__(self, robot: KinematicModel) -> None:
        self.robot = robot
        joints = robot.joints
        n_joints = len(joints)
        self.num_dofs = robot.num_dofs
        self.n_links = len(robot.link_names)
        self.root_index = robot.link_names.index(robot.root_link)
        joint_by_name = {joint.name: joint for joint in joints}
        self.type_code = np.array([_TYPE_CODES[joint.type] for joint in joints], dtype=np.int64)
        self.source_dof = np.zeros(n_joints, dtype=np.int64)
        self.multiplier = np.zeros(n_joints)
        self.offset = np.zeros(n_joints)
        for j, joint in enumerate(joints):
            if joint.type in ("floating", "planar", "fixed"):
                continue
            # Fold a mimic chain j -> leader -> ... -> owner of a DoF into value = m * q[dof] + o.
            m, o, current = 1.0, 0.0, joint
            while current.mimic is not None:
                o = m * current.mimic.offset + o
                m = m * current.mimic.multiplier
                current = joint_by_name[current.mimic.joint]
            if current.type == "fixed":
                m = 0.0
            else:
                self.source_dof[j] = current.dof_indices[0]
            self.multiplier[j], self.offset[j] = m, o
        self.has_source = self.multiplier != 0.0
        # joints whose value is not just their DoF (mimics, fixed joints' zero): the only ones _values scales
        self.scaled_joints = np.flatnonzero((self.multiplier != 1.0) | (self.offset != 0.0))

        self.origin = np.stack([joint.origin for joint in joints]) if joints else np.zeros((0, 4, 4))
        self.axis = np.stack([joint.axis for joint in joints]) if joints else np.zeros((0, 3))
        # origin @ K, origin @ K^2 (revolute) and origin @ [a; 0] in the translation column (prismatic).
        K = np.zeros((n_joints, 4, 4))
        K2 = np.zeros((n_joints, 4, 4))
        P = np.zeros((n_joints, 4, 4))
        for j in range(n_joints):
            if self.type_code[j] == _REVOLUTE:
                k = skew(self.axis[j])
                K[j, :3, :3] = k
                K2[j, :3, :3] = k @ k
            elif self.type_code[j] == _PRISMATIC:
                P[j, :3, 3] = self.axis[j]
        self.origin_K = self.origin @ K
        self.origin_K2 = self.origin @ K2
        self.origin_P = self.origin @ P
        self.motion_K, self.motion_K2, self.motion_P = K, K2, P
        self.multi_dof_joints = [j for j in range(n_joints) if self.type_code[j] in (_FLOATING, _PLANAR)]
        # Joints whose transform depends on q, and each joint's slot among them (-1: constant origin).
        self.moving_joints = np.array([j for j in range(n_joints) if self.has_source[j] or self.offset[j] != 0.0
                                       or j in self.multi_dof_joints],
                                      dtype=np.int64)
        self.local_basis = np.stack(
            [self.origin, self.origin_K, self.origin_K2, self.origin_P], axis=1
        )[self.moving_joints].reshape(len(self.moving_joints), 4, 16)
        self.moving_source = self.source_dof[self.moving_joints]
        self.moving_multiplier = self.multiplier[self.moving_joints]
        self.moving_offset = self.offset[self.moving_joints]
        self.moving_origin = self.origin[self.moving_joints]
        self.moving_origin_K = self.origin_K[self.moving_joints]
        self.moving_origin_K2 = self.origin_K2[self.moving_joints]
        self.moving_origin_P = self.origin_P[self.moving_joints]
        self.local_slot = np.full(n_joints, -1, dtype=np.int64)
        self.local_slot[self.moving_joints] = np.arange(len(self.moving_joints))
        self.planar_bases = {j: planar_basis(self.axis[j]) for j in self.multi_dof_joints
                             if self.type_code[j] == _PLANAR}

        link_index = {name: i for i, name in enumerate(robot.link_names)}
        self.parent_link = np.array([link_index[joint.parent] for joint in joints], dtype=np.int64)
        self.child_link = np.array([link_index[joint.child] for joint in joints], dtype=np.int64)
        # Topological order: parents before children (breadth first from the root).
        children: dict[int, list[int]] = {i: [] for i in range(self.n_links)}
        for j in range(n_joints):
            children[int(self.parent_link[j])].append(j)
        order: list[int] = []
        frontier = [self.root_index]
        while frontier:
            nxt: list[int] = []
            for link in frontier:
                for j in children[link]:
                    order.append(j)
                    nxt.append(int(self.child_link[j]))
            frontier = nxt
        self.order = order
        # (constant origin or None, moving-joint slot, parent link, child link) per joint, in topological order
        self._steps = [
            (None if self.local_slot[j] >= 0 else self.origin[j], int(self.local_slot[j]),
             int(self.parent_link[j]), int(self.child_link[j]))
            for j in order
        ]
        # Joints from the root to each link, root first.
        parent_joint = {int(self.child_link[j]): j for j in range(n_joints)}
        self.path: list[list[int]] = []
        for link in range(self.n_links):
            path: list[int] = []
            while link in parent_joint:
                j = parent_joint[link]
                path.append(j)
                link = int(self.parent_link[j])
            self.path.append(path[::-1])

    # -- input checking -------------------------------------------------------------------------------------
    def checked_q(self, q: npt.ArrayLike) -> FloatArray:
        """``q`` as a float64 array of shape ``(..., num_dofs)``, or a :class:`KinematicsError` saying why not."""
        array = np.asarray(q, dtype=np.float64)
        if array.ndim == 0 or array.shape[-1] != self.num_dofs:
            raise KinematicsError(
                f"q has shape {array.shape}, expected (..., {self.num_dofs}) for robot {self.robot.name!r} "
                f"(dofs: {', '.join(self.robot.dof_names) or 'none'})"
            )
        return array

    def resolve_link(self, link: str | int) -> int:
        """The index of ``link`` (a name or an index, checked)."""
        if isinstance(link, (int, np.integer)):
            if not 0 <= int(link) < self.n_links:
                raise KinematicsError(f"link index {link} out of range for {self.n_links} links")
            return int(link)
        return self.robot.link_index(link)

    # -- joint values and motions ---------------------------------------------------------------------------
    def _values(self, q: FloatArray) -> FloatArray:
        if self.num_dofs == 0:
            return np.broadcast_to(self.offset, (*q.shape[:-1], len(self.offset))).copy()
        values = np.take(q, self.source_dof, axis=-1)  # faster than fancy indexing along the last axis
        scaled = self.scaled_joints
        if scaled.size:
            values[..., scaled] = values[..., scaled] * self.multiplier[scaled] + self.offset[scaled]
        return values

    def joint_values(self, q: npt.ArrayLike) -> FloatArray:
        """Scalar value of every joint ``(..., n_joints)`` (radians or metres)."""
        return self._values(self.checked_q(q))

    def joint_motion(self, q: npt.ArrayLike) -> FloatArray:
        """Motion transform of every joint ``(..., n_joints, 4, 4)``; ``T_parent_child = origin @ motion``."""
        array = self.checked_q(q)
        values = self._values(array)[..., None, None]
        motion: FloatArray = np.eye(4) + np.sin(values) * self.motion_K + (1.0 - np.cos(values)) * self.motion_K2
        motion += values * self.motion_P
        for j in self.multi_dof_joints:
            motion[..., j, :, :] = self._multi_dof_motion(j, array)
        return motion

    def _multi_dof_motion(self, j: int, q: FloatArray) -> FloatArray:
        dofs = list(self.robot.joints[j].dof_indices)
        params = q[..., dofs]
        out = np.zeros((*q.shape[:-1], 4, 4))
        out[..., 3, 3] = 1.0
        if self.type_code[j] == _FLOATING:
            out[..., :3, :3] = rpy_to_matrix(params[..., 3:6])
            out[..., :3, 3] = params[..., 0:3]
        else:
            u, v = self.planar_bases[j]
            axis = self.axis[j]
            yaw = params[..., 2, None, None]
            k = skew(axis)
            out[..., :3, :3] = np.eye(3) + np.sin(yaw) * k + (1.0 - np.cos(yaw)) * (k @ k)
            out[..., :3, 3] = params[..., 0:1] * u + params[..., 1:2] * v
        return out

    # -- forward kinematics ---------------------------------------------------------------------------------
    def fk(self, q: npt.ArrayLike, *, out: FloatArray | None = None) -> FloatArray:
        """Link poses ``T_root_link (..., n_links, 4, 4)`` for ``q (..., num_dofs)``.

        ``out``: optional C-contiguous float64 array of the result's shape to write into (saves the cost of
        fresh memory when FK runs repeatedly on large batches); it is returned.
        """
        array = self.checked_q(q)
        batch_shape = array.shape[:-1]
        flat = array.reshape(math.prod(batch_shape), self.num_dofs)
        result_shape = (*batch_shape, self.n_links, 4, 4)
        if out is None:
            result = np.empty(result_shape)
        elif out.shape != result_shape or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise KinematicsError(
                f"out must be a C-contiguous float64 array of shape {result_shape}, got {out.dtype} {out.shape}"
            )
        else:
            result = out
        self._fk_into(flat, result.reshape(flat.shape[0], self.n_links, 4, 4))
        return result

    def _fk_into(self, flat: FloatArray, out: FloatArray) -> None:
        if flat.shape[0] <= _SMALL_BATCH:
            self._fk_small(flat, out)
        else:
            # One workspace for all blocks: it stays in cache, and the output is written once, in order.
            block = max(64, min(1024, _BLOCK_ENTRIES // self.n_links))
            workspace = np.empty((self.n_links, min(block, flat.shape[0]), 4, 4))
            workspace[self.root_index] = np.eye(4)
            for start in range(0, flat.shape[0], block):
                self._fk_block(flat[start:start + block], out[start:start + block], workspace)

    def _fk_block(self, q: FloatArray, out: FloatArray, workspace: FloatArray) -> None:
        """Link-major FK of ``q (N, num_dofs)`` into ``out (N, n_links, 4, 4)``.

        Poses and local transforms live as ``(link or joint, N, 4, 4)`` so that every matmul runs over
        contiguous stacks; fixed joints use their constant origin.
        """
        n = q.shape[0]
        local = self._moving_local(q)
        poses = workspace[:, :n]  # root already the identity
        matmul = np.matmul
        rows = (4 * n, 4)
        for origin, slot, parent, child in self._steps:
            if origin is None:
                matmul(poses[parent], local[slot], out=poses[child])
            else:  # a constant right factor: one (4N, 4) x (4, 4) product instead of N small ones
                matmul(poses[parent].reshape(rows), origin, out=poses[child].reshape(rows))
        out[...] = poses.transpose(1, 0, 2, 3)

    def _fk_small(self, q: FloatArray, out: FloatArray) -> None:
        local = self._moving_local(q)
        out[:, self.root_index] = np.eye(4)
        matmul = np.matmul
        for origin, slot, parent, child in self._steps:
            matmul(out[:, parent], local[slot] if origin is None else origin, out=out[:, child])

    def _moving_local(self, q: FloatArray) -> FloatArray:
        """``T_parent_child`` of the joints that move, ``(n_moving, N, 4, 4)``, for ``q (N, num_dofs)``."""
        n = q.shape[0]
        moving = self.moving_joints
        if n == 1 and self.num_dofs:
            # One configuration: plain broadcasting over the moving joints costs fewer numpy calls.
            value = (q[0, self.moving_source] * self.moving_multiplier + self.moving_offset)[:, None, None]
            single: FloatArray = self.moving_origin + np.sin(value) * self.moving_origin_K
            single += (1.0 - np.cos(value)) * self.moving_origin_K2
            single += value * self.moving_origin_P
            local_single = single[:, None]
            for j in self.multi_dof_joints:
                local_single[self.local_slot[j]] = self.origin[j] @ self._multi_dof_motion(j, q)
            return local_single
        values = self._values(q)[:, moving].T  # (n_moving, N)
        # origin + sin(v) origin K + (1 - cos(v)) origin K^2 + v origin P, as one stacked matmul
        coefficients = np.empty((len(moving), n, 4))
        coefficients[:, :, 0] = 1.0
        np.sin(values, out=coefficients[:, :, 1])
        np.cos(values, out=coefficients[:, :, 2])
        np.subtract(1.0, coefficients[:, :, 2], out=coefficients[:, :, 2])
        coefficients[:, :, 3] = values
        local: FloatArray = np.matmul(coefficients, self.local_basis).reshape(len(moving), n, 4, 4)
        for j in self.multi_dof_joints:
            local[self.local_slot[j]] = self.origin[j] @ self._multi_dof_motion(j, q)
        return local

    # -- Jacobian -------------------------------------------------------------------------------------------
    def jacobian(self, q: npt.ArrayLike, link: str | int) -> FloatArray:
        """Geometric Jacobian ``(..., 6, num_dofs)`` of ``link``'s origin in the root frame.

        Rows 0-2: linear velocity of the link origin (m/s per unit DoF velocity); rows 3-5: angular velocity
        (rad/s). Mimic joints add their multiplier times their column to their leader's DoF.
        """
        array = self.checked_q(q)
        link_index = self.resolve_link(link)
        batch_shape = array.shape[:-1]
        flat = array.reshape(math.prod(batch_shape), self.num_dofs)
        poses = self.fk(flat)
        return self.jacobian_from_poses(flat, poses, link_index).reshape(*batch_shape, 6, self.num_dofs)

    def jacobian_from_poses(self, q: FloatArray, poses: FloatArray, link_index: int) -> FloatArray:
        """:meth:`jacobian` ``(N, 6, num_dofs)`` for ``q (N, num_dofs)`` and its :meth:`fk` poses ``poses``."""
        n = q.shape[0]
        jac = np.zeros((n, 6, self.num_dofs))
        p_link = poses[:, link_index, :3, 3]
        for j in self.path[link_index]:
            code = self.type_code[j]
            if code == _FIXED or not (self.has_source[j] or code in (_FLOATING, _PLANAR)):
                continue
            T_root_joint = poses[:, self.parent_link[j]] @ self.origin[j]
            R = T_root_joint[:, :3, :3]
            if code in (_REVOLUTE, _PRISMATIC):
                axis_world = R @ self.axis[j]
                column = np.zeros((n, 6))
                if code == _REVOLUTE:
                    column[:, :3] = np.cross(axis_world, p_link - T_root_joint[:, :3, 3])
                    column[:, 3:] = axis_world
                else:
                    column[:, :3] = axis_world
                jac[:, :, self.source_dof[j]] += self.multiplier[j] * column
                continue
            dofs = self.robot.joints[j].dof_indices
            pivot = poses[:, self.child_link[j], :3, 3]
            if code == _FLOATING:
                rpy = q[:, list(dofs[3:6])]
                for k in range(3):
                    jac[:, :3, dofs[k]] = R[:, :, k]
                # d/d(yaw) about z of the joint frame; pitch about Rz(yaw) y; roll about Rz(yaw) Ry(pitch) x.
                yaw_R = rpy_to_matrix(np.stack([np.zeros(n), np.zeros(n), rpy[:, 2]], axis=-1))
                pitch_R = rpy_to_matrix(np.stack([np.zeros(n), rpy[:, 1], rpy[:, 2]], axis=-1))
                rotation_axes = [(dofs[5], R[:, :, 2]), (dofs[4], (R @ yaw_R)[:, :, 1]),
                                 (dofs[3], (R @ pitch_R)[:, :, 0])]
            else:
                u, v = self.planar_bases[j]
                jac[:, :3, dofs[0]] = R @ u
                jac[:, :3, dofs[1]] = R @ v
                rotation_axes = [(dofs[2], R @ self.axis[j])]
            for dof, axis_world in rotation_axes:
                jac[:, :3, dof] = np.cross(axis_world, p_link - pivot)
                jac[:, 3:, dof] = axis_world
        return jac
