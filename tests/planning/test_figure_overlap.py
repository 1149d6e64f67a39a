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


def test_a_jittering_link_is_drawn_once_and_each_hidden_copy_is_near_a_drawn_one() -> None:
    # the base creeps 0.4 mm per instant (0, 0.4, 0.8, 1.2 mm) and the tolerance is 0.5 mm: copy 2 hides under the
    # last, copy 1 is 0.8 mm from every drawn later copy and stays, copy 0 hides under copy 1
    ghosts = [ghost(0, x, (0,), base_z=4e-4 * k) for k, x in enumerate((0.0, 0.5, 1.0, 1.5))]
    base, drawn = frozenset({"base"}), frozenset()
    assert covered_links(ghosts, tolerance=5e-4) == (base, drawn, base, drawn)
    # a tolerance per ghost: copy 2 must stay, so copy 1 hides under it and copy 0 is too far from both
    assert covered_links(ghosts, tolerance=[5e-4, 5e-4, 1e-7, 1e-7]) == (drawn, base, drawn, drawn)


def test_the_tolerance_is_a_quarter_of_the_smallest_pixel_of_a_ghosts_panels() -> None:
    from apollo_blender_core.planning.figure.model import FigureCamera, FigurePlan, PageLayout, Panel
    from apollo_blender_core.planning.figure.overlap import pixel_size_m, pose_tolerances
    from apollo_blender_core.planning.picture import SENSOR_MM
    from apollo_blender_core.planning.scene_geometry import CameraPlacement

    def camera(name: str, orthographic: bool) -> FigureCamera:
        placement = CameraPlacement(np.zeros(3), np.eye(3), np.array([1.0, 0, 0, 0]), 2.0, 1.0, 0.1, 100.0)
        return FigureCamera(name, placement, orthographic, 50.0, (600, 400))

    persp, ortho = camera("iso", False), camera("top", True)
    assert pixel_size_m(ortho) == 1.0 / 600  # finer than the perspective camera's 2.4 mm
    assert abs(pixel_size_m(persp) - 2.0 * SENSOR_MM / 50.0 / 600) < 1e-15
    layout = PageLayout((600, 400), 100, (600, 400), 1, 1, ((0, 0),), ((0, 0),), None, 8)
    plan = FigurePlan("views", (ghost(0, 0.0, (0, 1)), ghost(0, 0.0, (0,)), ghost(0, 0.0, ())), (),
                      (persp, ortho), (Panel(1, 0.0, "iso"), Panel(1, 0.0, "top")), layout)
    assert pose_tolerances(plan) == (0.25 * pixel_size_m(ortho), 0.25 * pixel_size_m(persp), 1e-6)
