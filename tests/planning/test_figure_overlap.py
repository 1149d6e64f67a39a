"""Which ghost links a later ghost covers (the same robot, link and pose, in every panel of the earlier one), and how
many later ghosts of its robot each ghost is drawn under."""

from __future__ import annotations

import numpy as np

from apollo_blender_core.planning.figure.model import Ghost
from apollo_blender_core.planning.figure.overlap import covered_links, inset_steps


def ghost(robot: int, x_hand: float, panels: tuple[int, ...], base_z: float = 0.0) -> Ghost:
    T = np.repeat(np.eye(4)[None], 2, axis=0)
    T[0, 2, 3] = base_z
    T[1, 0, 3] = x_hand
    return Ghost(robot, f"r{robot}", 0.0, 1, ("base", "hand"), T, None, 1.0, panels)


def test_a_still_link_is_covered_by_the_later_ghost_in_the_same_panels() -> None:
    ghosts = [ghost(0, 0.0, (0,)), ghost(0, 0.5, (0,)), ghost(0, 1.0, (0,))]
    assert covered_links(ghosts) == (frozenset({"base"}), frozenset({"base"}), frozenset())


def test_other_robots_other_panels_and_moved_links_do_not_cover() -> None:
    ghosts = [ghost(0, 0.0, (0, 1)), ghost(0, 0.5, (0,)), ghost(1, 0.0, (0, 1)), ghost(0, 0.7, (1,), base_z=1e-3)]
    # ghost 0 is in panels 0 and 1: ghost 1 (panel 0 only) cannot cover it, ghost 2 is another robot, ghost 3's
    # base moved by 1 mm
    assert covered_links(ghosts) == (frozenset(), frozenset(), frozenset(), frozenset())


def test_a_pose_within_the_tolerance_is_the_same_pose() -> None:
    ghosts = [ghost(0, 0.0, (0,)), ghost(0, 1.0, (0,), base_z=5e-7)]
    assert covered_links(ghosts)[0] == frozenset({"base"})
    assert covered_links(ghosts, tolerance=1e-7)[0] == frozenset()


def test_inset_steps_count_the_later_ghosts_of_the_robot_in_a_shared_panel() -> None:
    ghosts = [ghost(0, 0.0, (0,)), ghost(1, 0.0, (0,)), ghost(0, 0.5, (0, 1)), ghost(0, 1.0, (1,)), ghost(0, 2.0, (2,))]
    assert inset_steps(ghosts) == (1, 0, 1, 0, 0)
    strip = [ghost(0, x, (n,)) for n, x in enumerate((0.0, 0.5, 1.0))]
    assert inset_steps(strip) == (0, 0, 0)
