"""Which ghost links another ghost covers exactly (pure): a link that does not move between two instants (the base of
a fixed arm, a wrist held still) would be drawn twice in the same place, and two copies of one mesh at one pose
flicker between their colours (z-fighting). The earlier copy is hidden where a later ghost of the same robot shows
the same link at the same pose in every panel that shows the earlier one, so the picture keeps the latest colour
and nothing else changes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from apollo_blender_core.planning.figure.model import Ghost

SAME_POSE_M = 1e-6
"""Two link poses are the same when no entry of their difference exceeds this (metres for the translation)."""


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
