"""Render quality presets (``--quality draft|preview|final`` with explicit options over them), and what a real
``replay --render`` prints: an estimate and a line per frame, no EGL retry lines, the URDF notes in one line."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apollo_blender_core.cli import build_parser
from apollo_blender_core.cli.common import quality_of
from apollo_blender_core.cli.render import settings_from_args
from apollo_blender_core.errors import RenderError
from apollo_blender_core.model.urdf import condense_warnings
from apollo_blender_core.planning.quality import DEFAULT_QUALITY, QUALITY_PRESETS, RenderQuality, resolve_quality
from apollo_blender_core.render_farm import RenderSettings


def test_presets_are_the_documented_settings() -> None:
    assert DEFAULT_QUALITY == "preview"
    assert {
        "draft": RenderQuality("draft", "workbench", 1, (640, 360)),
        "preview": RenderQuality("preview", "workbench", 1, (960, 540)),
        "final": RenderQuality("final", "cycles", 64, (1920, 1080)),
    } == QUALITY_PRESETS
    assert resolve_quality() == QUALITY_PRESETS["preview"]
    assert resolve_quality("FINAL").describe() == "1920x1080 (cycles, 64 samples)"


def test_explicit_options_override_the_preset() -> None:
    assert resolve_quality("draft", samples=8) == RenderQuality("draft", "workbench", 8, (640, 360))
    assert resolve_quality("final", resolution=(320, 240)).resolution == (320, 240)
    # another engine without samples takes that engine's count for the quality, not the preset's
    assert resolve_quality("preview", engine="cycles") == RenderQuality("preview", "cycles", 64, (960, 540))
    assert resolve_quality("draft", engine="eevee").samples == 4  # each EEVEE sample is a whole pass
    assert resolve_quality("draft", engine="cycles").samples == 16
    assert resolve_quality("final", engine="workbench").samples is None  # the look's 16-sample anti-aliasing
    assert resolve_quality("final", engine="cycles").samples == 64
    assert resolve_quality("final", engine="eevee", samples=16).samples == 16
    for bad, message in [({"quality": "best"}, "unknown quality 'best'"), ({"samples": 0}, "samples must be >= 1"),
                         ({"engine": "povray"}, "unknown engine 'povray'")]:
        with pytest.raises(RenderError, match=message):
            resolve_quality(**bad)


def test_replay_and_render_read_the_same_options() -> None:
    parser = build_parser()
    replay = parser.parse_args(["replay", "in.mcap", "--render", "o.png", "--quality", "final", "--engine",
                                "workbench", "--resolution", "64x48"])
    assert quality_of(replay) == RenderQuality("final", "workbench", None, (64, 48))  # the look's
    assert quality_of(parser.parse_args(["replay", "in.mcap", "-o", "s.blend"])) \
        == QUALITY_PRESETS["preview"]
    farm = settings_from_args(parser.parse_args(["render", "s.blend", "-o", "out.mp4", "--quality", "draft",
                                                 "--workers", "1"]))
    assert (farm.engine, farm.samples, farm.resolution, farm.quality) == ("workbench", 1, (640, 360), "draft")
    # the look changes the pixels, so it is part of the frames' names
    assert farm.digest() != RenderSettings(engine="workbench", samples=1, resolution=(640, 360)).digest()
    with pytest.raises(RenderError, match="unknown quality"):
        RenderSettings(quality="best")
    for command in (["replay", "--help"], ["render", "--help"]):
        with pytest.raises(SystemExit):
            parser.parse_args(command)


def test_unknown_attribute_notes_fold_into_one_line() -> None:
    notes = [f'r.urdf: Unknown attribute "{name}" in /robot/joint[@name=\'j{j}\']/dynamics'
             for j in range(7) for name in ("D", "K", "mu_coulomb", "mu_viscous")]
    warnings = ["r.urdf: dropped 2 <gazebo> element(s)", *notes, *notes[:3], "r.urdf: mesh 'm.stl' not found"]
    assert condense_warnings(warnings) == [
        "r.urdf: dropped 2 <gazebo> element(s)",
        "28 URDF notes (unknown attributes D, K, mu_coulomb, mu_viscous); --verbose lists them",
        "r.urdf: mesh 'm.stl' not found",
    ]
    assert condense_warnings(warnings, verbose=True) == [warnings[0], *notes, warnings[-1]]  # each once
    assert condense_warnings(notes[:1]) == notes[:1]  # one note stays as it is


def _panda_like_urdf(joints: int = 7) -> str:
    """A chain whose joints carry the four friction parameters urdf_parser_py does not know (like the Panda of
    example-robot-data): 4 notes per joint."""
    parts = ['<robot name="pandalike"><link name="l0"><visual><geometry><box size="0.2 0.2 0.1"/></geometry>'
             '</visual></link>']
    for j in range(1, joints + 1):
        parts.append(
            f'<link name="l{j}"><visual><origin xyz="0 0 0.1"/><geometry><box size="0.05 0.05 0.2"/></geometry>'
            f'</visual></link><joint name="j{j}" type="revolute"><parent link="l{j - 1}"/><child link="l{j}"/>'
            '<origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/>'
            '<dynamics D="1" K="7000" damping="0.003" friction="0.0" mu_coulomb="0" mu_viscous="16"/></joint>')
    return "".join(parts) + "</robot>"


def test_a_real_render_reports_progress_without_blender_noise(tmp_path: Path, monkeypatch: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    from test_replay_cli import write_session

    from apollo_blender_core.blender.render import probe_engine

    try:
        probe_engine("WORKBENCH")
    except RenderError as exc:
        pytest.skip(f"Workbench cannot render on this machine: {exc}")
    session = write_session(tmp_path / "panda.mcap", description=_panda_like_urdf(),
                            joint_names=tuple(f"j{j}" for j in range(1, 8)), positions=np.zeros((26, 7)),
                            seconds=0.5)
    env = {**os.environ, "APOLLO_BLENDER_CACHE": str(tmp_path / "cache")}
    env.pop("APOLLO_BLENDER_SKIP_PROBE", None)
    # a process of its own: Blender prints the EGL lines when a process opens its first GL context
    run = subprocess.run([sys.executable, "-m", "apollo_blender_core.cli", "replay", str(session), "--render",
                          str(tmp_path / "shot.png"), "--frames", "1:3", "--quality", "draft", "--resolution",
                          "64x48"], capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in tmp_path.glob("shot_*.png")) == ["shot_0001.png", "shot_0002.png",
                                                                   "shot_0003.png"]
    err_lines = run.stderr.replace("\r", "\n").splitlines()
    assert not [line for line in err_lines if "EGL Error" in line]
    assert [m.group(1) for line in err_lines if (m := re.fullmatch(r"frame (\d/3) \(\d+\.\d s\)", line))] \
        == ["1/3", "2/3", "3/3"]
    assert any(re.fullmatch(r"estimate: ~\d+ (s|min) for 3 frames at 64x48 \(WORKBENCH, 1 samples\); "
                            r"Ctrl-C to stop", line) for line in err_lines)
    notes = [line for line in run.stdout.splitlines() if "URDF notes" in line or "Unknown attribute" in line]
    assert notes == ["  note (pandalike): 28 URDF notes (unknown attributes D, K, mu_coulomb, mu_viscous); "
                     "--verbose lists them"]
    assert "Saved:" not in run.stdout


def test_robot_info_and_urdd_build_print_the_notes_once(tmp_path: Path, capsys: Any) -> None:
    from apollo_blender_core.cli import main

    urdf = tmp_path / "pandalike.urdf"
    urdf.write_text(_panda_like_urdf())
    folded = "28 URDF notes (unknown attributes D, K, mu_coulomb, mu_viscous); --verbose lists them"
    for argv in (["robot", "info", str(urdf)],
                 ["urdd", "build", str(urdf), "-o", str(tmp_path / "root"), "--no-meshes", "--quiet"]):
        assert main(argv) == 0
        out = capsys.readouterr().out
        assert out.count(folded) == 1 and "Unknown attribute" not in out
        assert main([*argv, "--verbose"] if argv[0] == "robot" else [*argv, "--verbose", "--force"]) == 0
        out = capsys.readouterr().out
        assert out.count("Unknown attribute") == 28 and folded not in out
