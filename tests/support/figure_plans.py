"""Figure plans built by hand from a scene plan (pure: no bpy), for the Blender figure tests: ghosts at chosen replay
frames with the robot's forward kinematics, one shared camera or one per view, a one-row page."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from apollo_blender_core.planning.figure.model import FigureCamera, FigurePlan, Ghost, PageLayout, Panel
from apollo_blender_core.planning.picture import LENS_MM, plan_picture_camera
from apollo_blender_core.planning.scene_geometry import frame_points_orthographic, view_direction

EARLY = np.array([0.1, 0.35, 0.95, 1.0])
LATE = np.array([0.95, 0.3, 0.1, 1.0])


def frame_times_s(scene_plan: Any) -> np.ndarray:
    stamps = np.asarray(scene_plan.replay.stamps_ns, np.int64)
    return (stamps - stamps[0]).astype(np.float64) / 1e9


def link_poses(scene_plan: Any, robot: int, index: int) -> np.ndarray:
    """(L, 4, 4) T_world_link of every link of robot ``robot`` on replay frame ``index``."""
    motion = scene_plan.replay.robots[robot]
    return np.asarray(motion.T_fixed_root[index], np.float64) @ motion.robot.fk(np.asarray(motion.q[index]))


def page(panels: int, panel_px: tuple[int, int]) -> PageLayout:
    w, h = panel_px
    return PageLayout((panels * w, h + 10), 300, panel_px, panels, 1, tuple((i * w, 0) for i in range(panels)),
                      tuple((i * w, h) for i in range(panels)), None, 8)


def ghosts_at(scene_plan: Any, indices: Sequence[int], *, strip: bool = False, fade: bool = False,
              solid_last: bool = True, links: Sequence[str] | None = None) -> tuple[Ghost, ...]:
    """A ghost of robot 0 on each replay frame index of ``indices``: gradient colours (or none with ``fade``),
    alpha rising to 1 at the last; each in panel 0 (``strip``: in its own panel)."""
    motion = scene_plan.replay.robots[0]
    names = list(motion.robot.link_names)
    chosen = names if links is None else list(links)
    times = frame_times_s(scene_plan)
    out = []
    for n, k in enumerate(indices):
        share = n / max(len(indices) - 1, 1)
        T = link_poses(scene_plan, 0, k)[[names.index(link) for link in chosen]]
        color = None if fade else (1 - share) * EARLY + share * LATE
        alpha = 0.15 + 0.85 * share if fade else 1.0
        if solid_last and n == len(indices) - 1:
            alpha = 1.0
        out.append(Ghost(0, motion.robot.name, float(times[k]), int(scene_plan.replay.frame_numbers[k]),
                         tuple(chosen), T, color, alpha, (n,) if strip else (0,)))
    return tuple(out)


def ghost_points(scene_plan: Any, ghosts: Sequence[Ghost]) -> np.ndarray:
    """Points to frame: every ghost's link origins plus a margin box of 0.3 m around each."""
    origins = np.concatenate([np.asarray(g.T_world_link)[:, :3, 3] for g in ghosts])
    corners = np.array([[x, y, z] for x in (-0.3, 0.3) for y in (-0.3, 0.3) for z in (-0.3, 0.3)])
    return (origins[:, None] + corners[None]).reshape(-1, 3)


def figure_camera(name: str, points: np.ndarray, panel_px: tuple[int, int], *, orthographic: bool = False,
                  azimuth_deg: float = -50.0, elevation_deg: float = 22.0) -> FigureCamera:
    if orthographic:
        placement = frame_points_orthographic(points, view_direction(azimuth_deg, elevation_deg),
                                              aspect=panel_px[0] / panel_px[1])
    else:
        placement = plan_picture_camera(points, panel_px, azimuth_deg=azimuth_deg,
                                        elevation_deg=elevation_deg).placement
    return FigureCamera(name, placement, orthographic, LENS_MM, panel_px)


def ghost_figure(scene_plan: Any, indices: Sequence[int], *, panel_px: tuple[int, int] = (64, 48),
                 trails: Sequence[str] = (), fade: bool = False) -> FigurePlan:
    """Kind ``ghosts``: every ghost in one panel on the last instant's frame, camera ``figure``."""
    ghosts = ghosts_at(scene_plan, indices, fade=fade)
    camera = figure_camera("figure", ghost_points(scene_plan, ghosts), panel_px)
    last = ghosts[-1]
    return FigurePlan("ghosts", ghosts, tuple(trails), (camera,), (Panel(last.frame, last.time_s, "figure"),),
                      page(1, panel_px))


def strip_figure(scene_plan: Any, indices: Sequence[int], *, panel_px: tuple[int, int] = (64, 48),
                 trails: Sequence[str] = ()) -> FigurePlan:
    """Kind ``strip``: a panel per instant through the one camera ``figure``, each showing its own ghost."""
    ghosts = ghosts_at(scene_plan, indices, strip=True)
    camera = figure_camera("figure", ghost_points(scene_plan, ghosts), panel_px)
    panels = tuple(Panel(g.frame, g.time_s, "figure", f"t = {g.time_s:.1f} s", f"caption {n}")
                   for n, g in enumerate(ghosts))
    return FigurePlan("strip", ghosts, tuple(trails), (camera,), panels, page(len(panels), panel_px))


def views_figure(scene_plan: Any, index: int, *, panel_px: tuple[int, int] = (64, 48)) -> FigurePlan:
    """Kind ``views``: one instant from a perspective ``iso`` and an orthographic ``top`` camera."""
    ghosts = ghosts_at(scene_plan, [index])
    points = ghost_points(scene_plan, ghosts)
    cameras = (figure_camera("iso", points, panel_px),
               figure_camera("top", points, panel_px, orthographic=True, azimuth_deg=-90.0, elevation_deg=89.0))
    g = ghosts[0]
    ghosts = (Ghost(g.robot, g.name, g.time_s, g.frame, g.links, g.T_world_link, g.color, g.alpha, (0, 1)),)
    panels = tuple(Panel(g.frame, g.time_s, c.name, c.name) for c in cameras)
    return FigurePlan("views", ghosts, (), cameras, panels, page(2, panel_px))
