"""Style files: per-topic colour, colour map, size, decay and visibility from YAML; every bad key or value is an
error naming the file, the topic and the key; a style reaches the plan of a replayed session."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_session import write_display_session

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import srgb_to_linear
from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.displays.model import DECAY_ALL
from apollo_blender_core.planning.displays.style import parse_style, read_style, with_style


def style_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "style.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_every_key_becomes_display_options_of_its_topic(tmp_path: Path) -> None:
    path = style_file(tmp_path, """
/scan: {color: "#ff8800", size: 0.02m, decay: all}
points: {color_map: viridis, color_range: [0, 2.5], color_by: axis, alpha: 0.5}
/plan: {color: [0.1, 0.2, 0.3], size: 0.05, decay: 2}
/camera/image_raw: {visible: false}
/odom:
/goal: {size: 5px}
""")
    overrides = read_style(path)
    assert set(overrides) == {"/scan", "/points", "/plan", "/camera/image_raw", "/goal"}  # names get their slash
    scan = DisplayOptions(topic_overrides=overrides).for_topic("/scan")
    assert scan.flat_color == pytest.approx((1.0, 136 / 255, 0.0)) and scan.color_mode == "flat"
    assert scan.point_size_m == 0.02 and scan.decay_s == DECAY_ALL
    points = DisplayOptions(topic_overrides=overrides).for_topic("/points")
    assert (points.color_map, points.color_range, points.color_mode, points.alpha) == ("viridis", (0, 2.5), "axis",
                                                                                       0.5)
    plan = DisplayOptions(topic_overrides=overrides).for_topic("/plan")
    assert plan.line_width_m == 0.05 and plan.decay_s == 2.0 and plan.flat_color == (0.1, 0.2, 0.3)
    assert plan.arrow_scale * (plan.arrow_shaft_length_m + plan.arrow_head_length_m) == pytest.approx(0.05)
    assert DisplayOptions(topic_overrides=overrides).for_topic("/camera/image_raw").visible is False
    # pixels of the picture, winning over metres given for every topic
    goal = DisplayOptions(point_size_m=0.3, topic_overrides=overrides).for_topic("/goal")
    assert (goal.point_size_px, goal.line_width_px, goal.arrow_length_px) == (5.0, 5.0, 5.0)
    assert (goal.point_size_m, goal.line_width_m, goal.arrow_scale) == (None, None, None)


def test_a_style_wins_over_the_command_line_for_its_topics_only(tmp_path: Path) -> None:
    path = style_file(tmp_path, "/scan: {decay: 3}\n")
    base = DisplayOptions(decay_s=1.0, topic_overrides={"/scan": {"point_size_m": 0.1}})
    styled = with_style(base, path)
    assert styled.for_topic("/scan").decay_s == 3.0 and styled.for_topic("/scan").point_size_m == 0.1
    assert styled.for_topic("/other").decay_s == 1.0
    assert with_style(base, None) is base


@pytest.mark.parametrize(("text", "message"), [
    ("/scan: {colour: red}\n", r"style file .*style.yaml: /scan: unknown key 'colour'; known keys: color, color_by"),
    ("/scan:\n  color: #ff8800\n", r"/scan: color: colour None: .*\(quote it: an unquoted # starts a YAML comment\)"),
    ("/scan: {color: #ff8800}\n", r"not valid YAML at line 2.*\(an unquoted # starts a YAML comment: quote colours"),
    ("/scan: {color: orange}\n", r"/scan: color: colour 'orange': give '#rrggbb'"),
    ("/scan: {color_map: jet}\n", r"/scan: color_map: 'jet' is not a colour map: use one of turbo, viridis"),
    ("/scan: {color_by: hue}\n", r"/scan: color_by: 'hue' is not a colouring: use one of auto, rgb"),
    ("/scan: {color_range: [3, 1]}\n", r"/scan: color_range: \[3, 1\]: give two finite numbers, min < max"),
    ("/scan: {color_range: wide}\n", r"/scan: color_range: 'wide': give \[min, max\]"),
    ("/scan: {size: 3 furlongs}\n", r"/scan: size: '3 furlongs': unknown unit 'furlongs'; use px \(pixels"),
    ("/scan: {size: -1}\n", r"/scan: size: -1: the size must be a positive"),
    ("/scan: {decay: soon}\n", r"/scan: decay: decay 'soon': give seconds >= 0"),
    ("/scan: {visible: maybe}\n", r"/scan: visible: 'maybe': give true or false"),
    ("/scan: {alpha: 2}\n", r"/scan: alpha: 2: give an opacity within 0..1"),
    ("/scan: red\n", r"/scan: expected keys \(color, color_by, .*\), got 'red'"),
    ("- /scan\n", r"style file .*: expected topics mapped to their style"),
    ("/scan: {color: [1, 0\n", r"style file .*style.yaml: not valid YAML at line 2"),
])
def test_bad_style_files_name_the_file_topic_and_key(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ReplayError, match=message):
        read_style(style_file(tmp_path, text))


def test_an_unreadable_style_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match=r"style file .*missing.yaml: cannot be read"):
        read_style(tmp_path / "missing.yaml")
    assert parse_style(None) == {}  # an empty file styles nothing


def test_a_style_reaches_the_plan_of_a_replayed_session(tmp_path: Path) -> None:
    from apollo_blender_core.planning.scene_plan import plan_scene

    session = write_display_session(tmp_path / "run.mcap")
    path = style_file(tmp_path, """
/plan: {color: "#0000ff"}
/scan: {color_map: gray, color_range: [0, 100]}
/points: {visible: false}
""")
    plan = plan_scene(session, camera="none", look="none", cache_dir=tmp_path / "cache",
                      display_options=with_style(DisplayOptions(), path))
    tracks = {t.topic: t for t in plan.displays}
    assert "/points" not in tracks and "/map" in tracks  # hidden: not even read; the rest as always
    np.testing.assert_allclose(tracks["/plan"].geometry.colors[:, :3], np.tile(srgb_to_linear((0, 0, 1)), (3, 1)),
                               atol=1e-6)
    (scale,) = tracks["/scan"].geometry.color_scales
    assert (scale.color_map, scale.low, scale.high) == ("gray", 0.0, 100.0)
    grey = tracks["/scan"].geometry.colors[:, :3]
    assert np.allclose(grey[:, 0], grey[:, 1]) and np.allclose(grey[:, 1], grey[:, 2])


def test_the_replay_command_reads_the_style_file(tmp_path: Path, capsys: Any) -> None:
    from apollo_blender_core.cli import main

    path = style_file(tmp_path, "/scan: {size: 2 parsecs}\n")
    code = main(["replay", str(tmp_path / "absent.mcap"), "-o", str(tmp_path / "x.blend"), "--style", str(path)])
    err = capsys.readouterr().err
    assert code == 1 and "error: style file" in err and "/scan: size: '2 parsecs'" in err
    assert "Traceback" not in err
