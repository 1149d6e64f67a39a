"""A session holding every malformed display case beside good data, replayed through the CLI with real bpy: the
replay does not stop, the good data is whole, the camera is finite and near the data, every malformed topic is named
in a warning, and the summary counts what each topic received, showed and skipped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.display_session import CLOUD_POINTS, SCAN_INVALID, SCAN_RAYS, S
from support.evaluated import evaluated_points
from support.malformed_displays import (
    HAS_PILLOW,
    MALFORMED,
    MESSAGES,
    big_endian_xyz,
    message_times_ns,
    write_malformed_session,
)

from apollo_blender_core.cli import main

FPS = 30


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The replayed .blend and the summary the CLI printed."""
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    folder = tmp_path_factory.mktemp("malformed")
    session = write_malformed_session(folder / "bad.mcap")
    out = folder / "x.blend"
    import contextlib
    import io

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["replay", str(session), "-o", str(out), "--cache-dir", str(folder / "cache"), "--quiet"])
    assert code == 0, printed.getvalue()
    return out, printed.getvalue()


def shown_message(frame: int) -> int | None:
    t_ns = round((frame - 1) / FPS * S) + message_times_ns()[0] - round(0.2 * S)
    shown = [k for k, at in enumerate(message_times_ns()) if at <= t_ns]
    return shown[-1] if shown else None


def test_every_malformed_topic_is_named_in_one_warning_and_counted(replayed: tuple[Path, str]) -> None:
    _, summary = replayed
    for topic, (msgtype, _, reason) in MALFORMED.items():
        warnings = [line for line in summary.splitlines() if line.startswith(f"  warning: {topic}:")]
        assert len(warnings) == 1, (topic, warnings)
        assert f"{MESSAGES} of {MESSAGES} {msgtype} message(s) read are skipped, not shown (first: " in warnings[0]
        assert reason in warnings[0], (topic, warnings[0])
        assert f"  display {topic} (" in summary and f"): {MESSAGES} messages received, 0 shown, {MESSAGES} skipped" \
            in summary.split(f"  display {topic} (", 1)[1].splitlines()[0]
    assert ("  warning: /near_unit_goal: orientation (0, 0, 0, 0.98) of norm 0.98 is normalised (as RViz does)"
            in summary)
    assert "  warning: /k_unset/camera_info: K has focal lengths fx=0, fy=0; the camera projects with P" in summary
    assert ("  warning: /uncalibrated/image_raw: its CameraInfo topic /uncalibrated/camera_info has no message that "
            "can be shown") in summary
    assert "display /points (points): 5 messages received, 5 shown, " in summary
    assert "display /echoes (points): 5 messages received, 5 shown, 15 points" in summary  # first echoes
    if HAS_PILLOW:  # the PNGs of a good CompressedImage topic are shown beside the one whose bytes are corrupt
        assert "display /k_unset/image_compressed (camera_image): 5 messages received, 5 shown" in summary
        assert not [line for line in summary.splitlines() if "/k_unset/image_compressed:" in line]
    assert "Traceback" not in summary and "error:" not in summary


def test_the_good_data_is_whole(replayed: tuple[Path, str]) -> None:
    import bpy

    out, _ = replayed
    bpy.ops.wm.open_mainfile(filepath=str(out))
    collections = {c.name: c for c in bpy.data.collections["replay"].children}
    cloud = collections["displays/points"].all_objects[0]
    scan = collections["displays/scan"].all_objects[0]
    big = collections["displays/big_endian_points"].all_objects[0]
    for frame in (1, 6, 7, 20, 30, 40, 50, 61):
        k = shown_message(frame)
        assert len(evaluated_points(bpy, cloud, frame)) == (0 if k is None else CLOUD_POINTS[k % 3]), frame
        assert len(evaluated_points(bpy, scan, frame)) == (0 if k is None else SCAN_RAYS - SCAN_INVALID[k % 3]), frame
        world = evaluated_points(bpy, big, frame)
        if k is None:
            assert len(world) == 0
            continue
        base_x = 0.5 * (message_times_ns()[k] - message_times_ns()[0] + round(0.2 * S)) / S
        expected = big_endian_xyz() + np.array([base_x, 0.0, 0.5])  # lidar sits 0.5 m above base_link
        np.testing.assert_allclose(np.sort(world, axis=0), np.sort(expected, axis=0), atol=1e-5)
    camera = collections["displays/k_unset/camera_info"].all_objects[0]
    assert camera.type == "CAMERA" and camera.name == "displays/k_unset/camera_info"
    assert len(collections["displays/k_unset/image_raw"].all_objects) >= 1
    assert len(collections["displays/uncalibrated/image_raw"].all_objects) == 0
    if HAS_PILLOW:
        shown = collections["displays/k_unset/image_compressed"].all_objects
        assert len(shown) == MESSAGES
        for obj in shown:  # each a plane textured with its 8 x 6 PNG
            texture = next(n for n in obj.data.materials[0].node_tree.nodes if n.type == "TEX_IMAGE")
            assert len(obj.data.vertices) >= 4 and tuple(texture.image.size) == (8, 6), obj.name
    for topic in MALFORMED:  # nothing of them is shown: no object, or an empty one
        for obj in collections["displays" + topic].all_objects:
            assert obj.type == "MESH" and len(obj.data.vertices) == 0, (topic, obj.name, obj.type)


def test_the_camera_is_finite_and_near_the_data(replayed: tuple[Path, str]) -> None:
    import bpy

    out, _ = replayed
    bpy.ops.wm.open_mainfile(filepath=str(out))
    scene = bpy.context.scene
    assert scene.camera is not None
    for frame in (1, 30, 61):
        scene.frame_set(frame)
        M = np.array(scene.camera.matrix_world)
        assert np.isfinite(M).all()
        assert np.linalg.norm(M[:3, 3] - [1.0, 0.0, 0.5]) < 20.0, M[:3, 3]
    for obj in scene.objects:
        assert np.isfinite(np.array(obj.matrix_world)).all(), obj.name
