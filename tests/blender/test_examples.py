"""Every paper example runs as printed and renders a non-blank picture (Workbench, small, FXAA)."""

from __future__ import annotations

import runpy
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from blender_images import image_pixels  # noqa: E402
from conftest import ROOT, shared_data  # noqa: E402

EXAMPLES = ROOT / "examples"
SCRIPTS = sorted(EXAMPLES.glob("[0-9][0-9]_*.py"))
USES_UR5 = {s.stem for s in SCRIPTS if "resources_root()" in s.read_text()}
NEEDS_MESHES = {"04_convex_hulls": "convex_hull", "05_convex_decomposition": "convex_decomposition"}


@pytest.fixture(scope="module")
def ur5_root(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A resources root with the ``ur5`` URDD, built once from the shared UR5 (decompositions come from the
    build's cache after the first run)."""
    from apollo_blender_core.urdd import build_urdd

    urdf_dir = shared_data("urdf", "ur5")
    root = tmp_path_factory.mktemp("robots")
    build_urdd(urdf_dir / "ur_description" / "urdf" / "ur5.urdf", root, name="ur5", progress=False,
               package_paths={"ur_description": urdf_dir / "ur_description"})
    from apollo_blender_core.urdd import ResourcesRootDirectory

    sub = ResourcesRootDirectory(root).get_subdirectory("ur5")
    n_links = len(sub.to_chain_numpy().robot.link_names)
    _built.update(kind for kind in NEEDS_MESHES.values() if any(sub.mesh_paths(kind, i) for i in range(n_links)))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("APOLLO_ROBOTS_DIR", str(root))
        patch.syspath_prepend(str(EXAMPLES))
        yield root


_built: set[str] = set()  # mesh kinds the URDD build could make in this environment


def test_every_example_is_short_and_uses_the_two_preludes() -> None:
    assert len(SCRIPTS) >= 10
    for script in SCRIPTS:
        text = script.read_text()
        assert len(text.splitlines()) < 100, script.name
        assert "from apollo_blender_core.prelude import *" in text, script.name
        assert "from apollo_blender_core.prelude_bpy import *" in text, script.name


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_example_renders_a_non_blank_image(script: Path, ur5_root: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    kind = NEEDS_MESHES.get(script.stem)
    if kind is not None and kind not in _built:
        pytest.skip(f"the URDD build made no {kind} meshes in this environment (a missing optional dependency of "
                    f"build_urdd, e.g. scipy or vhacdx)")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    out = tmp_path / f"{script.stem}.png"
    monkeypatch.setattr(sys, "argv", [str(script), "--render", str(out), "--resolution", "160x100", "--samples", "1"])
    runpy.run_path(str(script), run_name="__main__")
    pixels = image_pixels(out)
    assert pixels.shape[:2] == (100, 160)
    rgb = pixels[..., :3]
    # the white world and the light grey ground (0.93 in Workbench, as in EEVEE and Cycles)
    background = np.all(rgb > 0.85, axis=-1) & (np.ptp(rgb, axis=-1) < 0.04)
    covered = 1.0 - background.mean()
    assert 0.05 < covered < 0.95, f"{script.stem}: the subject covers {covered:.0%} of the picture"
    # framed: the subject reaches near two opposite borders of the picture
    rows, cols = np.nonzero(~background)
    assert (rows.min() <= 15 and rows.max() >= 84) or (cols.min() <= 20 and cols.max() >= 139), script.stem
    if script.stem in USES_UR5:
        robots = {obj.get("apollo_robot") for obj in bpy.data.objects} - {None}
        assert robots, f"{script.stem} spawned no robot"
