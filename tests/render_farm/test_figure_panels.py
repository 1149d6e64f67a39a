"""A figure's panels rendered on a real Dask cluster on loopback (two workers, each with its Blender process) are
the panels rendered in this process: the workers need only the saved .blend and a panel's index."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="needs the render extra (dask[distributed])")
pytest.importorskip("bpy", reason="the figure's scene and the farm's workers need Blender's bpy module")
pytest.importorskip("PIL", reason="the panels are compared with Pillow")

from support.arm_session import write_arm_session

from apollo_blender_core.errors import RenderError
from apollo_blender_core.render_farm import RenderSettings, farm_client
from apollo_blender_core.render_farm.cluster import quiet_dask_logs
from apollo_blender_core.render_farm.panels import panel_name, render_panels_on_farm

pytestmark = pytest.mark.slow
STRIP_S = (0.0, 1.0, 2.0)


def pixels(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int16)


@pytest.fixture(scope="module")
def figure_scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path], tuple[int, int]]:
    """A strip of three panels of the recorded arm, saved as a .blend, and its panels rendered here."""
    from apollo_blender_core.blender.figure import apply_figure_plan, render_panels
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.figure.model import FigureOptions
    from apollo_blender_core.planning.figure.plan import figure_span, plan_figure
    from apollo_blender_core.planning.replay_plan import ReplayOptions
    from apollo_blender_core.planning.scene_plan import plan_scene

    folder = tmp_path_factory.mktemp("figure")
    options = FigureOptions(strip_s=STRIP_S, width_in=2.4, dpi=100)
    start_s, end_s = figure_span(options)
    plan = plan_scene(write_arm_session(folder / "arm.mcap"), ReplayOptions(start_s=start_s, end_s=end_s),
                      cache_dir=folder / "cache", still=True, default_trails="figure")
    figure = plan_figure(plan, options)
    result = apply_scene_plan(plan)
    apply_figure_plan(result, figure)
    blend = result.save(folder / "figure.blend")
    local = render_panels(result.scene, folder / "local", samples=1)
    return blend, local, figure.layout.panel_px


def test_farm_panels_equal_the_panels_rendered_here(figure_scene: tuple[Path, list[Path], tuple[int, int]],
                                                    tmp_path: Path) -> None:
    blend, local, panel_px = figure_scene
    settings = RenderSettings(resolution=panel_px, samples=1, threads=1)
    with quiet_dask_logs(), farm_client(2, blender_threads=1, lazy=False) as client:
        farm = render_panels_on_farm(client, blend, len(STRIP_S), tmp_path / "farm", settings, progress=False)
    assert [path.name for path in farm] == [panel_name(i) for i in range(len(STRIP_S))]
    for here, there in zip(local, farm, strict=True):
        a, b = pixels(here), pixels(there)
        assert a.shape == b.shape == (panel_px[1], panel_px[0], 3)
        assert np.abs(a - b).max() <= 2, f"{there.name} differs from {here.name}"
    first, last = pixels(farm[0]), pixels(farm[-1])
    assert np.abs(first - last).max() > 50, "the panels show the arm at different instants"


def test_a_panel_the_figure_lacks_is_an_error(figure_scene: tuple[Path, list[Path], tuple[int, int]],
                                              tmp_path: Path) -> None:
    blend, _, panel_px = figure_scene
    settings = RenderSettings(resolution=panel_px, samples=1, threads=1)
    with quiet_dask_logs(), farm_client(1, blender_threads=1, lazy=False) as client, \
            pytest.raises(RenderError, match=r"1 of 4 panel\(s\) failed to render twice; panel 3: .*outside 0\.\.2"):
        render_panels_on_farm(client, blend, len(STRIP_S) + 1, tmp_path / "farm", settings, progress=False)
