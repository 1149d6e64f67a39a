"""``apollo-blender live`` for real, headless: a publisher process (1 kHz joint states, TF, markers, a latched
description) on the isolated loopback domain, and the command recording it and keying it into a .blend."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_live_engine import TIMEOUT_S, Traffic, make_live_robot, traffic_env

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from mcap.reader import make_reader  # noqa: E402

PY = sys.executable
MATCHED = re.compile(r"live: (/\S+): (\d+) publishers? matched")
TOPICS = {"/robot_description", "/joint_states", "/tf", "/visualization_marker_array"}


@pytest.fixture(scope="module")
def live_robot(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return make_live_robot(tmp_path_factory)


def live_run(tmp_path: Path, env: dict[str, str], live_robot: dict[str, Any], *, duration_s: float,
             traffic_args: list[str], kill_after_s: float | None = None) -> tuple[subprocess.CompletedProcess[str],
                                                                                  Traffic]:
    """Start ``live --record --o`` and the publisher; let the publisher go once every topic matched."""
    log = tmp_path / "live.log"
    command = [PY, "-m", "apollo_blender_core.cli", "live", "--duration", str(duration_s), "--record",
               str(tmp_path / "session.mcap"), "-o", str(tmp_path / "live.blend"), "--package-path",
               f"{live_robot['package']}={live_robot['package_dir']}"]
    with log.open("w") as out:
        live = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT, text=True)
        traffic = Traffic(tmp_path, env, "--description", str(live_robot["urdf"]), *traffic_args)
        try:
            deadline = time.monotonic() + TIMEOUT_S
            while {t for t, n in MATCHED.findall(log.read_text()) if int(n) >= 1} < TOPICS:
                assert time.monotonic() < deadline and live.poll() is None, log.read_text()[-3000:]
                time.sleep(0.05)
            traffic.go.touch()
            if kill_after_s is not None:
                while '"ready"' not in traffic.log.read_text():
                    time.sleep(0.02)
                time.sleep(kill_after_s)  # what this test is about: the publisher dies mid-run
                traffic.process.kill()
            live.wait(duration_s + TIMEOUT_S)
        finally:
            if live.poll() is None:
                live.kill()
            traffic.close()
    return subprocess.CompletedProcess(command, live.returncode, log.read_text(), ""), traffic


def session_counts(path: Path) -> dict[str, int]:
    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None and summary.statistics is not None, "the session has no summary: not complete"
    return {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}


def keyed_poses(blend: Path) -> tuple[tuple[int, int], dict[str, np.ndarray]]:
    """(frame range, {object of the replay collection: (F, 4, 4) world matrices at every frame})."""
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    objects = list(bpy.data.collections["replay"].all_objects)
    frames = range(scene.frame_start, scene.frame_end + 1)
    poses: dict[str, list[np.ndarray]] = {obj.name: [] for obj in objects}
    for frame in frames:
        scene.frame_set(frame)
        for obj in objects:
            poses[obj.name].append(np.array(obj.matrix_world))
    return (scene.frame_start, scene.frame_end), {name: np.array(m) for name, m in poses.items()}


def replay(tmp_path: Path, env: dict[str, str], live_robot: dict[str, Any]) -> Path:
    out = tmp_path / "replay.blend"
    result = subprocess.run([PY, "-m", "apollo_blender_core.cli", "replay", str(tmp_path / "session.mcap"), "-o",
                             str(out), "--quiet", "--package-path",
                             f"{live_robot['package']}={live_robot['package_dir']}"],
                            env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return out


def test_live_records_every_message_and_keys_the_scene_as_replay_would(
        tmp_path: Path, ros_env: dict[str, str], live_robot: dict[str, Any]) -> None:
    env = traffic_env(ros_env, live_robot)
    result, traffic = live_run(tmp_path, env, live_robot, duration_s=10.0, traffic_args=[
        "--duration", "3", "--joint-rate", "1000", "--tf-rate", "50", "--marker-array-rate", "30"])
    assert result.returncode == 0, result.stdout[-3000:]
    report = traffic.report()
    assert report is not None
    assert session_counts(tmp_path / "session.mcap") == report["sent"]  # every message the publisher sent
    assert "lost: 0 messages" in result.stdout
    live_range, live_poses = keyed_poses(tmp_path / "live.blend")
    replay_range, replay_poses = keyed_poses(replay(tmp_path, env, live_robot))
    assert live_range == replay_range and live_range[1] - live_range[0] > 60
    assert live_poses.keys() == replay_poses.keys() and any(":link6" in name for name in live_poses)
    for name, poses in live_poses.items():
        assert np.abs(poses - replay_poses[name]).max() <= 1e-6, name
    moving = live_poses[next(n for n in live_poses if n.endswith(":link6"))]
    assert np.ptp(moving[:, :3, 3], axis=0).max() > 0.01  # the keyed arm moves


def test_a_publisher_dying_mid_run_leaves_a_valid_session_and_scene(
        tmp_path: Path, ros_env: dict[str, str], live_robot: dict[str, Any]) -> None:
    env = traffic_env(ros_env, live_robot)
    result, _ = live_run(tmp_path, env, live_robot, duration_s=5.0, kill_after_s=1.0, traffic_args=[
        "--duration", "30", "--joint-rate", "1000", "--tf-rate", "50", "--marker-array-rate", "30"])
    assert result.returncode == 0, result.stdout[-3000:]
    counts = session_counts(tmp_path / "session.mcap")
    assert counts["/robot_description"] == 1 and 200 < counts["/joint_states"] < 30_000
    live_range, live_poses = keyed_poses(tmp_path / "live.blend")
    assert live_range[1] > live_range[0] and any(":link6" in name for name in live_poses)
    _, replay_poses = keyed_poses(replay(tmp_path, env, live_robot))
    assert all(np.abs(poses - replay_poses[name]).max() <= 1e-6 for name, poses in live_poses.items())
