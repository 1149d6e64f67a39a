"""Where ghosts of one robot would draw the same surface twice (pure), and how the Blender layer keeps them apart.

Two copies of one surface in one place flicker between their colours (z-fighting):

- a link that does not move between two instants (the base of a fixed arm, a wrist held still, or a link whose
  real joint state only jitters) would be drawn twice in the same place: :func:`covered_links` says where a later
  copy that is drawn shows the same link of the same robot at the same pose (within a fraction of a pixel,
  :func:`pose_tolerances`) in every panel that shows the earlier one, and the earlier copy is hidden;
- a link that turns about an axis of its own symmetry (a UR arm's shoulder about the base joint) keeps part of its
  surface in place: :func:`inset_steps` ranks each ghost among those of its robot drawn in the same panels after
  it, and each step insets its surfaces by :data:`INSET_M` along their normals, so a later ghost's surface lies just
  outside an earlier one's and shows, and the last ghost keeps its exact geometry.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from apollo_blender_core.planning.figure.model import FigureCamera, FigurePlan, FloatArray, Ghost
from apollo_blender_core.planning.picture import SENSOR_MM
from apollo_blender_core.planning.scene_geometry import lens_tangents

SAME_POSE_M = 1e-6
"""The default tolerance of :func:`covered_links`: no entry of two poses' difference exceeds it (metres for the
translation; rotation entries count as the motion of a point 1 m from the link's origin)."""
PIXEL_FRACTION = 0.25
"""The tolerance :func:`pose_tolerances` gives a ghost: this fraction of the smallest pixel of its panels."""
INSET_M = 5e-5
"""How far each step of :func:`inset_steps` moves a ghost's surfaces inwards: far more than a depth buffer resolves
at a figure's distances, far less than a pixel."""


def pixel_size_m(camera: FigureCamera) -> float:
    """The width in metres one pixel of ``camera`` covers where it is aimed (its frame's centre)."""
    width, height = camera.resolution
    if camera.orthographic:  # the scale spans the larger side, as the sensor does
        return float(camera.placement.ortho_scale) / max(width, height)
    tan_x, _ = lens_tangents(camera.lens_mm, SENSOR_MM, width, height)
    return 2.0 * float(camera.placement.distance) * tan_x / width


def pose_tolerances(plan: FigurePlan) -> tuple[float, ...]:
    """For each ghost, :data:`PIXEL_FRACTION` of the smallest pixel of the cameras of its panels: a link that moves
    less than that between two copies draws the same picture (and ``SAME_POSE_M`` for a ghost in no panel)."""
    cameras = {camera.name: camera for camera in plan.cameras}
    tolerances = []
    for ghost in plan.ghosts:
        sizes = [pixel_size_m(cameras[plan.panels[n].camera]) for n in ghost.panels
                 if 0 <= n < len(plan.panels) and plan.panels[n].camera in cameras]
        tolerances.append(max(PIXEL_FRACTION * min(sizes), SAME_POSE_M) if sizes else SAME_POSE_M)
    return tuple(tolerances)


def covered_links(ghosts: Sequence[Ghost], *,
                  tolerance: float | Sequence[float] = SAME_POSE_M) -> tuple[frozenset[str], ...]:
    """For each ghost, the names of its links that a later, drawn copy covers: the same robot, the same link within
    ``tolerance`` (one for all, or one per ghost) of the same ``T_world_link``, and shown in (at least) every panel
    the earlier ghost is in. Each hidden copy is within the tolerance of one that is drawn."""
    tolerances = ([float(tolerance)] * len(ghosts) if isinstance(tolerance, (int, float))
                  else [float(t) for t in tolerance])
    if len(tolerances) != len(ghosts):
        raise ValueError(f"{len(tolerances)} tolerances for {len(ghosts)} ghosts; give one, or one per ghost")
    drawn: list[dict[str, FloatArray]] = [{} for _ in ghosts]
    covered: list[frozenset[str]] = [frozenset()] * len(ghosts)
    for k in range(len(ghosts) - 1, -1, -1):  # latest first: a copy is compared with the copies actually drawn
        ghost = ghosts[k]
        mine = set(ghost.panels)
        later = [drawn[j] for j in range(k + 1, len(ghosts))
                 if ghosts[j].robot == ghost.robot and mine <= set(ghosts[j].panels)]
        names: set[str] = set()
        for link, T in zip(ghost.links, np.asarray(ghost.T_world_link, np.float64), strict=True):
            if any(link in poses and float(np.max(np.abs(poses[link] - T))) <= tolerances[k] for poses in later):
                names.add(link)
            else:
                drawn[k][link] = T
        covered[k] = frozenset(names)
    return tuple(covered)


def inset_steps(ghosts: Sequence[Ghost]) -> tuple[int, ...]:
    """For each ghost, how many later ghosts of the same robot share a panel with it (0 for the last one, and for
    every ghost of a strip, where each panel shows one)."""
    return tuple(sum(1 for later in ghosts[k + 1:] if later.robot == ghost.robot
                     and set(later.panels) & set(ghost.panels)) for k, ghost in enumerate(ghosts))
