"""Where ghosts of one robot would draw the same surface twice (pure), and how the Blender layer keeps them apart.

Two copies of one surface in one place flicker between their colours (z-fighting):

- a link that does not move between two instants (the base of a fixed arm, a wrist held still) would be drawn twice
  in the same place: :func:`covered_links` says where a later ghost of the same robot shows the same link at the
  same pose in every panel that shows the earlier one, and the earlier copy is hidden;
- a link that turns about an axis of its own symmetry (a UR arm's shoulder about the base joint) keeps part of its
  surface in place: :func:`inset_steps` ranks each ghost among those of its robot drawn in the same panels after
  it, and each step insets its surfaces by :data:`INSET_M` along their normals, so a later ghost's surface lies just
  outside an earlier one's and shows, and the last ghost keeps its exact geometry.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from apollo_blender_core.planning.figure.model import Ghost

SAME_POSE_M = 1e-6
"""Two link poses are the same when no entry of their difference exceeds this (metres for the translation)."""
INSET_M = 5e-5
"""How far each step of :func:`inset_steps` moves a ghost's surfaces inwards: far more than a depth buffer resolves
at a figure's distances, far less than a pixel."""


def covered_links(ghosts: Sequence[Ghost], *, tolerance: float = SAME_POSE_M) -> tuple[frozenset[str], ...]:
    """For each ghost, the names of its links that a later ghost covers: the same robot, the same link within
    ``tolerance`` of the same ``T_world_link``, and shown in (at least) every panel the earlier ghost is in."""
    covered: list[frozenset[str]] = []
    for k, ghost in enumerate(ghosts):
        mine = set(ghost.panels)
        names: set[str] = set()
        for later in ghosts[k + 1:]:
            if later.robot != ghost.robot or not mine <= set(later.panels):
                continue
            poses = dict(zip(later.links, np.asarray(later.T_world_link, np.float64), strict=True))
            for link, T in zip(ghost.links, np.asarray(ghost.T_world_link, np.float64), strict=True):
                other = poses.get(link)
                if other is not None and float(np.max(np.abs(other - T))) <= tolerance:
                    names.add(link)
        covered.append(frozenset(names))
    return tuple(covered)


def inset_steps(ghosts: Sequence[Ghost]) -> tuple[int, ...]:
    """For each ghost, how many later ghosts of the same robot share a panel with it (0 for the last one, and for
    every ghost of a strip, where each panel shows one)."""
    return tuple(sum(1 for later in ghosts[k + 1:] if later.robot == ghost.robot
                     and set(later.panels) & set(ghost.panels)) for k, ghost in enumerate(ghosts))
