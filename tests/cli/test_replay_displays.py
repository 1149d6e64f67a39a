"""World displays end to end: a session with one topic of every display type replayed through the CLI into a
.blend (reopened with bpy), topic selection, ``info`` listing the display topics, ``convert`` keeping them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_session import (
    CLOUD_POINTS,
    DISPLAY_TOPICS,
    MESSAGE_TIMES_S,
    SCAN_INVALID,
    SCAN_RAYS,
    write_display_session,
)
from support.evaluated import evaluated_point_count, evaluated_points

from apollo_blender_core.cli import main
from apollo_blender_core.session import read_session
from apollo_blender_core.session.display_reading import DisplayReading

FPS = 30


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_display_session(tmp_path_factory.mktemp("displays") / "run.mcap", malformed=2)


def shown_message(frame: int) -> int | None:
    """The message of a display topic a replay frame shows (frame 1 is the session start, 30 fps)."""
    t = (frame - 1) / FPS
    shown = [k for k, at in enumerate(MESSAGE_TIMES_S) if at <= t]
    return shown[-1] if shown else None


def replay(tmp_path: Path, session: Path, *extra: str) -> Path:
    """Replay ``session`` into ``tmp_path/scene.blend`` through the CLI."""
    out = tmp_path / "scene.blend"
    code = main(["replay", str(session), "-o", str(out), "--quiet", "--cache-dir", str(tmp_path / "cache"), *extra])
    assert code == 0
    return out


def display_collections(bpy: Any) -> dict[str, Any]:
    replay = bpy.data.collections["replay"]
    return {c.name: c for c in replay.children if c.name.startswith("displays/")}


def test_every_display_type_becomes_its_collection_with_the_points_of_each_frame(
        tmp_path: Path, session: Path, capsys: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    out = replay(tmp_path, session)
    summary = capsys.readouterr().out
    assert "display /points (points): 5 messages received, 3 shown, 2 skipped, 180 points" in summary
    assert "2 of 5 sensor_msgs/msg/PointCloud2 message(s) read are skipped" in summary  # the garbage ones

    bpy.ops.wm.open_mainfile(filepath=str(out))
    collections = display_collections(bpy)
    # and the trail of the robot's base, which drives 1 m in odom
    assert set(collections) == {"displays/" + topic.lstrip("/") for topic in DISPLAY_TOPICS} | {
        "displays/trail/base_link"}
    assert all(len(c.all_objects) >= 1 for c in collections.values())
    cloud = collections["displays/points"].all_objects[0]
    scan = collections["displays/scan"].all_objects[0]
    for frame in (1, 7, 8, 16, 22, 23, 31, 37, 38, 61):
        k = shown_message(frame)
        assert evaluated_point_count(bpy, cloud, frame) == (0 if k is None else CLOUD_POINTS[k]), frame
        assert evaluated_point_count(bpy, scan, frame) == (0 if k is None else SCAN_RAYS - SCAN_INVALID[k]), frame


def test_the_cloud_lies_where_tf_put_its_sensor_at_the_header_stamp(tmp_path: Path, session: Path) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    out = replay(tmp_path, session, "--displays", "/points")
    bpy.ops.wm.open_mainfile(filepath=str(out))
    obj = display_collections(bpy)["displays/points"].all_objects[0]
    world = evaluated_points(bpy, obj, 31)  # message 1, stamped 0.71 s: base_link at x = 0.355, lidar 0.5 above
    n = CLOUD_POINTS[1]
    expected = np.stack([np.linspace(0, 1, n) + 0.5 * MESSAGE_TIMES_S[1], np.full(n, 0.1),
                         np.linspace(-0.2, 0.2, n) + 0.5], axis=1)
    np.testing.assert_allclose(np.sort(world, axis=0), np.sort(expected, axis=0), atol=1e-5)


def test_displays_none_and_a_topic_list_select(tmp_path: Path, session: Path, capsys: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    out = replay(tmp_path, session, "--displays", "none")
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert display_collections(bpy) == {}
    out = replay(tmp_path, session, "--displays", "scan,/map", "--point-size", "0.05")
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert set(display_collections(bpy)) == {"displays/scan", "displays/map"}
    capsys.readouterr()
    assert main(["replay", str(session), "-o", str(tmp_path / "x.blend"), "--quiet", "--displays", "/nope"]) == 1
    err = capsys.readouterr().err
    assert "error: --displays /nope: not a display topic" in err and "/points" in err and "Traceback" not in err


def test_decay_and_time_stride_reach_the_planner(tmp_path: Path, session: Path, capsys: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    out = replay(tmp_path, session, "--displays", "/points", "--decay", "0.1", "--time-stride", "0.6")
    summary = capsys.readouterr().out
    assert "display /points (points): 5 messages received, 2 shown, 120 points" in summary  # 0.21 and 1.21 s
    bpy.ops.wm.open_mainfile(filepath=str(out))
    cloud = display_collections(bpy)["displays/points"].all_objects[0]
    assert evaluated_point_count(bpy, cloud, 8) == CLOUD_POINTS[0]  # 0.233 s: within 0.1 s of 0.21 s
    assert evaluated_point_count(bpy, cloud, 16) == 0  # 0.5 s: decayed
    assert evaluated_point_count(bpy, cloud, 38) == CLOUD_POINTS[2]


def test_info_lists_the_display_topics_with_counts_sizes_and_kinds(session: Path, capsys: Any) -> None:
    assert main(["info", str(session)]) == 0
    out = capsys.readouterr().out
    assert "  display   /points  5 messages (all checked, 2 skipped), " in out
    assert "-> points (first shown: 50 points, coloured by height)" in out
    assert "/scan  3 messages (all checked), 0.00 MB -> points (first shown: 20 points, coloured by range)" in out
    assert "/map  3 messages (all checked)" in out and "-> map (first shown: 10 x 8 cells of 0.1 m)" in out
    assert "/camera/image_raw  3 messages (all checked)" in out
    assert "-> camera_image (first shown: 8 x 6 pixels (rgb8))" in out
    assert main(["info", str(session), "--json"]) == 0
    displays = json.loads(capsys.readouterr().out)["displays"]
    assert set(displays) == set(DISPLAY_TOPICS)
    assert displays["/scan"]["kind"] == "points" and displays["/scan"]["count"] == 3
    assert (displays["/scan"]["color"], displays["/map"]["color"]) == ("range", "")
    assert displays["/display_planned_path"]["kind"] == "trajectory"
    assert displays["/points"]["bytes"] > sum(12 * n for n in CLOUD_POINTS)
    assert (displays["/points"]["checked"], displays["/points"]["skipped"]) == (5, 2)
    assert displays["/points"]["skip_reason"].startswith("malformed sensor_msgs/msg/PointCloud2")


def test_convert_keeps_every_display_topic(tmp_path: Path, session: Path) -> None:
    out = tmp_path / "converted.mcap"
    assert main(["convert", str(session), "-o", str(out), "--quiet", "--no-meshes"]) == 0
    before = read_session(session, displays=DisplayReading())
    after = read_session(out, displays=DisplayReading())
    assert set(after.displays) == set(DISPLAY_TOPICS)
    for topic, messages in before.displays.items():
        again = after.displays[topic]
        assert (again.msgtype, again.received, again.size_bytes) == (messages.msgtype, messages.received,
                                                                      messages.size_bytes)
        np.testing.assert_array_equal(again.log_times_ns, messages.log_times_ns)


def test_legend_draws_the_colour_bar_of_the_cloud_on_the_still(tmp_path: Path, session: Path, capsys: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    image = pytest.importorskip("PIL.Image", reason="the legend is drawn with Pillow")
    from apollo_blender_core.model.colors import color_map_srgb

    still = tmp_path / "still.png"
    code = main(["replay", str(session), "--render", str(still), "--quiet", "--cache-dir", str(tmp_path / "cache"),
                 "--displays", "/points", "--legend", "--quality", "draft", "--resolution", "320x180"])
    out = capsys.readouterr().out
    assert code == 0 and "legend on 1 picture(s): /points height, m" in out
    pixels = np.asarray(image.open(still).convert("RGB")).astype(float)
    corner = pixels[:90, 240:].reshape(-1, 3)  # the legend's corner: the map's ends are there
    for end in (0.0, 1.0):
        colour = np.round(color_map_srgb("turbo", [end])[0] * 255)
        assert np.any(np.all(np.abs(corner - colour) <= 3, axis=1)), end
    capsys.readouterr()
    assert main(["replay", str(session), "--render", str(tmp_path / "v.mp4"), "--legend"]) == 1
    assert "error: --legend draws on rendered stills: give --render OUT.png" in capsys.readouterr().err
