"""The default picture of real logs nobody on this project wrote (``../shared/data/bags/real_world``): a 2-D laser
run, a humanoid's coloured depth cloud and an outdoor robot's odometry without TF. Each is replayed with default
options and rendered small twice, with its displays and with them hidden (the same scene, camera and ground): the
displays must change at least 1 % of the pixels, or at least half as many pixels as display points in view, and the
coloured cloud must render in its own mean hue."""

from __future__ import annotations

import colorsys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from blender_images import image_pixels  # noqa: E402
from conftest import shared_data  # noqa: E402

from apollo_blender_core.blender.replay_scene import apply_scene_plan  # noqa: E402
from apollo_blender_core.model.colors import linear_to_srgb  # noqa: E402
from apollo_blender_core.planning.displays import ArrowSet, PointSet  # noqa: E402
from apollo_blender_core.planning.displays.lines import PolylineSet  # noqa: E402
from apollo_blender_core.planning.scene_plan import plan_scene  # noqa: E402

RESOLUTION = (320, 180)
LOGS = {"laser_grid_run1": "run1_fixed.bag", "jsk_watercan": "watercan.bag", "husky_localization": "test1.bag"}
CHANGED = 0.05  # a pixel differs when one channel moves by more than this (sRGB, 0..1)
HUE_TOLERANCE = 0.05  # of the colour circle (18 degrees)


def shown_points(track: Any, frame: int) -> np.ndarray:
    """The world points a display track shows on ``frame``: cloud and scan points, line vertices, arrow bases."""
    g = track.geometry
    if isinstance(g, PointSet):
        start, end = g.point_frames()
        return np.asarray(g.points, np.float64)[(start <= frame) & (frame < end)]
    if isinstance(g, PolylineSet):
        start, end = (np.repeat(np.asarray(f), g.counts) for f in (g.start_frame, g.end_frame))
        return np.asarray(g.points, np.float64)[(start <= frame) & (frame < end)]
    if isinstance(g, ArrowSet):
        start, end = (np.repeat(np.asarray(f), g.counts) for f in (g.start_frame, g.end_frame))
        return np.asarray(g.T_world_arrow, np.float64)[(start <= frame) & (frame < end), :3, 3]
    return np.zeros((0, 3))


def hue(rgb: np.ndarray) -> float:
    return colorsys.rgb_to_hsv(*(float(c) for c in rgb))[0]


def render_stills(name: str, out: Path) -> dict[str, Any]:
    """One real log replayed with default options (a still at the last frame, sized for the small picture) and
    rendered with its displays and without them."""
    bag = shared_data("bags", "real_world", name, LOGS[name])
    plan = plan_scene(bag, cache_dir=out / "cache", still=True, resolution=RESOLUTION)
    result = apply_scene_plan(plan)
    shown = result.render(out / "with.png", resolution=RESOLUTION)[0]
    for collection in result.built.display_collections.values():
        collection.hide_render = True
    hidden = result.render(out / "without.png", resolution=RESOLUTION)[0]
    return {"name": name, "plan": plan, "with": image_pixels(shown)[..., :3], "without": image_pixels(hidden)[..., :3],
            "frame": result.frame_end}


@pytest.fixture(scope="module")
def stills_of(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], dict[str, Any]]:
    """The stills of a log by its folder name, each rendered once per module."""
    rendered: dict[str, dict[str, Any]] = {}

    def stills(name: str) -> dict[str, Any]:
        if name not in rendered:
            rendered[name] = render_stills(name, tmp_path_factory.mktemp(name))
        return rendered[name]

    return stills


@pytest.mark.parametrize("name", sorted(LOGS))
def test_the_displays_show_in_the_default_still(stills_of: Callable[[str], dict[str, Any]], name: str) -> None:
    stills = stills_of(name)
    plan, frame = stills["plan"], stills["frame"]
    changed = np.abs(stills["with"] - stills["without"]).max(axis=2) > CHANGED
    points = np.concatenate([shown_points(t, frame) for t in plan.displays])
    assert plan.picture is not None and len(points)
    width, height = RESOLUTION
    xy = plan.picture.pixels(points)
    in_view = int(((xy[:, 0] >= 0) & (xy[:, 0] < width) & (xy[:, 1] >= 0) & (xy[:, 1] < height)
                   & (plan.picture.depths(points) > 0)).sum())
    share = changed.mean()
    assert in_view > 0, f"{stills['name']}: no display point in the picture"
    assert share >= 0.01 or changed.sum() >= 0.5 * in_view, (
        f"{stills['name']}: the displays change {changed.sum()} pixels ({100 * share:.2f} %) for {in_view} display "
        "points in view")


def test_the_coloured_cloud_renders_in_its_own_hue(stills_of: Callable[[str], dict[str, Any]]) -> None:
    stills = stills_of("jsk_watercan")  # the one log whose cloud has its own colours (x, y, z, rgb)
    (cloud,) = [t for t in stills["plan"].displays if isinstance(t.geometry, PointSet)]
    own = linear_to_srgb(np.asarray(cloud.geometry.colors[:, :3])).mean(axis=0)
    changed = np.abs(stills["with"] - stills["without"]).max(axis=2) > CHANGED
    # the pixels the cloud covers, not its shadow on the ground: those that got more saturated, not just darker
    saturation = np.ptp(stills["with"], axis=2) - np.ptp(stills["without"], axis=2)
    covered = changed & (saturation > CHANGED)
    assert covered.sum() > 100
    rendered = stills["with"][covered].mean(axis=0)
    difference = abs(hue(rendered) - hue(own))
    assert min(difference, 1 - difference) < HUE_TOLERANCE, (own, rendered)
