"""Inverse kinematics: damped least squares over a :class:`~apollo_blender_core.model.kinematics.KinematicTree`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from apollo_blender_core.errors import KinematicsError
from apollo_blender_core.model.elements import FloatArray
from apollo_blender_core.model.kinematics import KinematicTree
from apollo_blender_core.model.transforms import rotation_error

__all__ = ["IKResult", "solve_ik"]


@dataclass(frozen=True)
class IKResult:
    """Outcome of inverse kinematics.

    Attributes:
        q: ``(num_dofs,)`` best configuration found (within the limits).
        success: both errors within the tolerance.
        iterations: iterations spent over all attempts.
        position_error: metres, at ``q``. rotation_error: radians, at ``q`` (0 when position-only).
    """

    q: FloatArray
    success: bool
    iterations: int
    position_error: float
    rotation_error: float


def _sample_configuration(rng: np.random.Generator, lower: FloatArray, upper: FloatArray) -> FloatArray:
    low = np.where(np.isfinite(lower), lower, np.where(np.isfinite(upper), upper - 2 * math.pi, -math.pi))
    high = np.where(np.isfinite(upper), upper, np.where(np.isfinite(lower), lower + 2 * math.pi, math.pi))
    return rng.uniform(low, high)


def solve_ik(
    tree: KinematicTree,
    link: str | int,
    T_target: npt.ArrayLike,
    *,
    q0: npt.ArrayLike | None = None,
    position_only: bool = False,
    tol: float = 1e-6,
    max_iterations: int = 200,
    restarts: int = 20,
    seed: int | None = 0,
    parallel: int = 8,
) -> IKResult:
    """Damped least squares (Levenberg-Marquardt damping) with joint-limit clamping and random restarts.

    Up to ``parallel`` attempts run side by side as one numpy batch (the first from ``q0``, the others from
    random configurations within the limits); an attempt that stalls or spends ``max_iterations`` is replaced
    by a fresh random one until ``restarts`` extra attempts are used. The first attempt to converge wins.

    Args:
        link: name or index of the link whose origin should reach ``T_target (4, 4)`` (root frame).
        q0: first guess ``(num_dofs,)``; default: zeros clipped into the limits.
        position_only: match only the position (3 equations instead of 6).
        tol: success when the position error (m) and rotation error (rad) are both at most ``tol``.
        max_iterations: per attempt. restarts: attempts beyond the first. seed: of the restarts' randomness.

    Returns:
        :class:`IKResult`; a miss is ``success=False`` with the best configuration found, never an exception.

    Raises:
        KinematicsError: bad arguments (unknown link, wrong shapes) only.
    """
    robot = tree.robot
    link_index = tree.resolve_link(link)
    target = np.asarray(T_target, dtype=np.float64)
    if target.shape != (4, 4) or not np.all(np.isfinite(target)):
        raise KinematicsError(f"T_target must be a finite (4, 4) transform, got shape {target.shape}")
    lower, upper = robot.lower, robot.upper
    start = np.zeros(robot.num_dofs) if q0 is None else tree.checked_q(q0).reshape(robot.num_dofs).copy()
    start = np.clip(start, lower, upper)
    rng = np.random.default_rng(seed)
    rows = 3 if position_only else 6
    path = tree.path[link_index]
    active = sorted({int(tree.source_dof[j]) for j in path if tree.has_source[j]}
                    | {d for j in path for d in robot.joints[j].dof_indices})
    target_p, target_R = target[:3, 3], target[:3, :3]
    active_lower, active_upper = lower[active], upper[active]

    def evaluate(q: FloatArray) -> tuple[FloatArray, FloatArray]:
        poses = tree.fk(q)
        error = np.empty((q.shape[0], rows))
        error[:, :3] = target_p - poses[:, link_index, :3, 3]
        if not position_only:
            error[:, 3:] = rotation_error(target_R, poses[:, link_index, :3, :3])
        return error, poses

    def converged(error: FloatArray) -> npt.NDArray[np.bool_]:
        ok: npt.NDArray[np.bool_] = np.linalg.norm(error[:, :3], axis=1) <= tol
        if not position_only:
            ok &= np.linalg.norm(error[:, 3:], axis=1) <= tol
        return ok

    total_attempts = restarts + 1
    width = max(1, min(parallel, total_attempts))
    q = np.empty((width, robot.num_dofs))
    q[0] = start
    for k in range(1, width):
        q[k] = _sample_configuration(rng, lower, upper)
    started = width
    error, poses = evaluate(q)
    cost = np.einsum("ij,ij->i", error, error)
    damping = np.full(width, 1e-2)
    steps = np.zeros(width, dtype=np.int64)
    alive = np.ones(width, dtype=bool)
    best_q, best_error, best_cost = start, error[0], float(cost[0])
    iterations = 0
    eye = np.eye(rows)
    while True:
        done = converged(error) & alive
        if done.any():
            k = int(np.flatnonzero(done)[np.argmin(cost[done])])
            best_q, best_error = q[k].copy(), error[k]
            break
        finished = alive & ((damping > 1e4) | (steps >= max_iterations))
        for k in np.flatnonzero(finished):
            if cost[k] < best_cost:
                best_q, best_error, best_cost = q[k].copy(), error[k], float(cost[k])
            if started < total_attempts:
                q[k] = _sample_configuration(rng, lower, upper)
                started += 1
                damping[k], steps[k] = 1e-2, 0
            else:
                alive[k] = False
        if finished.any():
            error, poses = evaluate(q)
            cost = np.einsum("ij,ij->i", error, error)
        if not alive.any():
            break
        iterations += int(alive.sum())
        jac = tree.jacobian_from_poses(q, poses, link_index)[:, :rows][:, :, active]
        step = _damped_step(jac, error, damping, eye)
        # DoFs that the step would push through a limit they already sit on are frozen and the step solved again,
        # so that the other DoFs make up for them instead of the clamp undoing part of the step.
        q_active = q[:, active]
        blocked = ((q_active <= active_lower) & (step < 0)) | ((q_active >= active_upper) & (step > 0))
        if blocked.any():
            step = _damped_step(np.where(blocked[:, None, :], 0.0, jac), error, damping, eye)
        q_new = q.copy()
        q_new[:, active] += step
        np.clip(q_new, lower, upper, out=q_new)
        error_new, poses_new = evaluate(q_new)
        cost_new = np.einsum("ij,ij->i", error_new, error_new)
        accept = (cost_new < cost) & alive
        q[accept], error[accept], poses[accept], cost[accept] = (
            q_new[accept], error_new[accept], poses_new[accept], cost_new[accept])
        damping = np.where(accept, np.maximum(damping * 0.3, 1e-9), damping * 5.0)
        steps += 1
    position_error = float(np.linalg.norm(best_error[:3]))
    rotation_error_rad = 0.0 if position_only else float(np.linalg.norm(best_error[3:]))
    success = position_error <= tol and rotation_error_rad <= tol
    return IKResult(q=best_q, success=success, iterations=iterations, position_error=position_error,
                    rotation_error=rotation_error_rad)


def _damped_step(jac: FloatArray, error: FloatArray, damping: FloatArray, eye: FloatArray) -> FloatArray:
    """``J^T (J J^T + lambda I)^-1 e`` per batch entry: ``jac (N, rows, n)``, ``error (N, rows)`` -> ``(N, n)``."""
    jac_t = np.swapaxes(jac, 1, 2)
    lhs = jac @ jac_t + damping[:, None, None] * eye
    step: FloatArray = (jac_t @ np.linalg.solve(lhs, error[:, :, None]))[:, :, 0]
    return step
