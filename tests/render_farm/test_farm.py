"""The render farm on real Dask clusters on loopback and real Blender render processes (Workbench, 64x48).

One embedded cluster of two single-thread workers (each with its Blender process) serves most tests; a scheduler
and two worker processes started with the `dask` command line serve the tests of a cluster reached by address
and of a Dask worker lost mid-job.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="needs the render extra (dask[distributed])")
imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="needs the render extra (imageio-ffmpeg)")
pytest.importorskip("bpy", reason="the farm's workers need Blender's bpy module")

from scenes import write_moving_cube_scene  # noqa: E402

from apollo_blender_core.blender.frame_render import partial_path  # noqa: E402
from apollo_blender_core.cli import main  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402
from apollo_blender_core.render_farm import (  # noqa: E402
    FrameReport,
    RenderSettings,
    farm_client,
    frame_name,
    render_scene,
    scene_digest,
)
from apollo_blender_core.render_farm.cluster import quiet_dask_logs  # noqa: E402

pytestmark = pytest.mark.slow
SETTINGS = RenderSettings(resolution=(64, 48), samples=1, threads=1)  # the CLI's default preview quality, 64x48
FRAMES = 12


def png_pixels(path: Path) -> np.ndarray:
    """(h, w, 3) uint8 pixels of a PNG, decoded by FFmpeg."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    pixels = np.frombuffer(next(reader), dtype=np.uint8).reshape(height, width, 3)
    reader.close()
    return pixels


def frame_pixels(folder: Path) -> dict[str, np.ndarray]:
    return {path.name: png_pixels(path) for path in sorted(folder.glob("*.png"))}


def assert_same_frames(one: Path, two: Path, names: Iterable[str] | None = None) -> None:
    """The two folders hold the same frames (all of them, or those ``names``), pixel for pixel."""
    first, second = frame_pixels(one), frame_pixels(two)
    if names is not None:
        first, second = ({name: frames[name] for name in names} for frames in (first, second))
    assert sorted(first) == sorted(second) and len(first) == FRAMES
    for name in first:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_moving_cube_scene(tmp_path_factory.mktemp("scene") / "cube.blend", frames=FRAMES)


@pytest.fixture(scope="module")
def client() -> Iterator[object]:
    with farm_client(2, blender_threads=1, lazy=False) as farm:
        yield farm


@pytest.fixture(scope="module")
def reference(client: object, scene: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[FrameReport]]:
    """The scene rendered by the two-worker cluster, with every frame report."""
    reports: list[FrameReport] = []
    out = tmp_path_factory.mktemp("two_workers") / "frames"
    result = render_scene(client, scene, out, settings=SETTINGS, chunk=2, progress=False,  # type: ignore[arg-type]
                          on_frame=reports.append)
    assert not result.failed and len(result.rendered) == FRAMES
    return out, reports


@pytest.fixture(scope="module")
def dask_cli_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A scheduler and two single-thread worker processes started with `python -m dask`; yields the scheduler's
    address."""
    folder = tmp_path_factory.mktemp("dask_cli")
    info = folder / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    logs = [open(folder / name, "wb") for name in ("scheduler.log", "worker.log")]
    scheduler = subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
                                  "127.0.0.1:0", "--scheduler-file", str(info)], stdout=logs[0], stderr=logs[0])
    processes = [scheduler]
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        processes.append(subprocess.Popen([*dask, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                           "--nworkers", "2", "--no-dashboard"], stdout=logs[1], stderr=logs[1]))
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
            process.wait(timeout=60)
        for log in logs:
            log.close()


def test_two_workers_render_each_frame_once_under_its_content_name(
        scene: Path, reference: tuple[Path, list[FrameReport]]) -> None:
    out, reports = reference
    assert sorted(report.frame for report in reports) == list(range(1, FRAMES + 1))
    assert len({report.worker for report in reports}) == 2, "both workers took chunks"
    expected = {frame_name(scene_digest(scene), SETTINGS, frame) for frame in range(1, FRAMES + 1)}
    assert {path.name for path in out.iterdir()} == expected
    pixels = frame_pixels(out)
    first, last = pixels[min(expected)], pixels[max(expected)]
    assert np.abs(first.astype(int) - last).max() > 50, "the cube moves, so the frames differ"


def test_a_cluster_started_with_the_dask_cli_renders_the_same_frames(
        scene: Path, reference: tuple[Path, list[FrameReport]], dask_cli_cluster: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    video = tmp_path / "clip.mp4"
    code = main(["render", str(scene), "-o", str(video), "--scheduler", dask_cli_cluster, "--resolution", "64x48",
                 "--threads", "1", "--quiet"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert f"{FRAMES} frames rendered" in captured.out and "device: OpenGL" in captured.out
    assert "dask dashboard: http://127.0.0.1:" in captured.err and "distributed." not in captured.err
    assert_same_frames(reference[0], tmp_path / "clip_frames")  # one worker renders what two did
    count, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert count == FRAMES and seconds == pytest.approx(FRAMES / 24, abs=0.05)


def test_a_rerun_renders_nothing_and_another_scene_never_mixes_in(
        client: object, scene: Path, reference: tuple[Path, list[FrameReport]], tmp_path: Path) -> None:
    out = reference[0]
    before = {path.name: path.stat().st_mtime_ns for path in out.iterdir()}
    again = render_scene(client, scene, out, settings=SETTINGS, progress=False)  # type: ignore[arg-type]
    assert again.rendered == {} and again.reused == list(range(1, FRAMES + 1))
    assert {path.name: path.stat().st_mtime_ns for path in out.iterdir()} == before
    shared = shutil.copytree(out, tmp_path / "shared", copy_function=shutil.copy2)
    other = write_moving_cube_scene(tmp_path / "red.blend", frames=FRAMES, color=(0.9, 0.1, 0.1))
    mixed = render_scene(client, other, shared, settings=SETTINGS, frames=(1, 3),  # type: ignore[arg-type]
                         progress=False)
    assert sorted(mixed.rendered) == [1, 2, 3] and mixed.reused == []
    assert len(list(shared.iterdir())) == FRAMES + 3
    assert_same_frames(out, shared, names=before)  # the first scene's frames are untouched


def test_shipped_bytes_equal_the_shared_path(
        client: object, scene: Path, reference: tuple[Path, list[FrameReport]], tmp_path: Path) -> None:
    result = render_scene(client, scene, tmp_path / "shipped", settings=SETTINGS, chunk=3, ship=True,  # type: ignore[arg-type]
                          progress=False)
    assert len(result.rendered) == FRAMES
    assert_same_frames(reference[0], tmp_path / "shipped")


def removed_workers(client: object, since: float) -> list[dict[str, object]]:
    """The scheduler's own record of workers it removed (lost or asked to leave) after ``since`` (its clock)."""
    events = client.get_events("all")  # type: ignore[attr-defined]
    return [event for stamp, event in events
            if stamp >= since and isinstance(event, dict) and event.get("action") == "remove-worker"]


def scheduler_time(client: object) -> float:
    import time as clock

    return float(client.run_on_scheduler(clock.time))  # type: ignore[attr-defined]


@pytest.mark.parametrize("where", ["embedded", "dask-cli"])
def test_a_hundred_frames_on_two_workers_restart_nothing(
        client: object, dask_cli_cluster: str, tmp_path: Path, where: str) -> None:
    scene = write_moving_cube_scene(tmp_path / "long.blend", frames=100, step_m=0.02)
    small = RenderSettings(resolution=(32, 24), samples=1, threads=1)
    with contextlib.ExitStack() as stack:
        farm = client if where == "embedded" else stack.enter_context(farm_client(scheduler=dask_cli_cluster))
        farm.wait_for_workers(2, timeout=120)  # type: ignore[attr-defined]
        workers_before = set(farm.nthreads())  # type: ignore[attr-defined]
        since = scheduler_time(farm)
        result = render_scene(farm, scene, tmp_path / "frames", settings=small, progress=False)  # type: ignore[arg-type]
        assert not result.failed and sorted(result.rendered) == list(range(1, 101))
        assert removed_workers(farm, since) == [], "Dask removed no worker"
        assert set(farm.nthreads()) == workers_before, "the same workers, none restarted"  # type: ignore[attr-defined]
        assert result.lost_workers == []
    by_worker: dict[str, set[int | None]] = {}
    for report in result.rendered.values():
        by_worker.setdefault(report.worker, set()).add(report.pid)
    assert len(by_worker) == 2, "both workers rendered"
    assert all(len(pids) == 1 for pids in by_worker.values()), f"one Blender process per worker: {by_worker}"


def test_a_few_cheap_frames_start_one_worker_and_one_blender(scene: Path, tmp_path: Path) -> None:
    with farm_client(2, blender_threads=1) as lazy:
        result = render_scene(lazy, scene, tmp_path / "few", settings=SETTINGS, frames=(1, 3),  # type: ignore[arg-type]
                              progress=False)
        assert len(result.rendered) == 3
        assert len(lazy.nthreads()) == 1, "the second worker was never started"  # type: ignore[attr-defined]
        assert len({report.pid for report in result.rendered.values()}) == 1
        cluster = lazy.cluster  # type: ignore[attr-defined]
        assert cluster.start_s is not None and cluster.start_s > 0  # measured on the first worker
        # a job whose work left outlasts a start-up many times over gets the second worker (Dask starts it)
        assert cluster.grow(frames_left=1000, frame_s=10 * cluster.start_s, chunks_waiting=4, idle=0.2) == 0, \
            "no idle core, no new worker"
        assert cluster.grow(frames_left=1000, frame_s=10 * cluster.start_s, chunks_waiting=4, idle=4.0) == 1
        lazy.wait_for_workers(2, timeout=120)  # type: ignore[attr-defined]
        assert cluster.grow(frames_left=1000, frame_s=10 * cluster.start_s, chunks_waiting=4, idle=4.0) == 0, \
            "at most 2"


@pytest.mark.parametrize("ship", [False, True], ids=["shared", "shipped"])
def test_a_killed_blender_process_loses_only_its_unfinished_frame(
        client: object, scene: Path, reference: tuple[Path, list[FrameReport]], tmp_path: Path, ship: bool) -> None:
    killed: list[FrameReport] = []
    written_at: dict[int, int] = {}
    out = tmp_path / "frames"
    names = {frame: frame_name(scene_digest(scene), SETTINGS, frame) for frame in range(1, FRAMES + 1)}

    def kill_first_blender(report: FrameReport) -> None:
        if not killed:
            assert report.pid is not None
            os.kill(report.pid, signal.SIGKILL)  # mid-chunk: the chunk of 4 has 3 frames to go
            killed.append(report)
        if report.pid == killed[0].pid:
            written_at[report.frame] = (out / names[report.frame]).stat().st_mtime_ns

    notes: list[str] = []
    result = render_scene(client, scene, out, settings=SETTINGS, chunk=4, ship=ship,  # type: ignore[arg-type]
                          progress=False, on_frame=kill_first_blender, notice=notes.append)
    assert not result.failed and sorted(result.rendered) == list(range(1, FRAMES + 1))
    assert {r.pid for r in result.rendered.values()} - {killed[0].pid}, "a new Blender process took over"
    assert_same_frames(reference[0], out)
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "no partial files left"
    for frame, mtime in written_at.items():  # what the dead process delivered was not rendered again
        assert (out / names[frame]).stat().st_mtime_ns == mtime
    assert notes == [] and result.lost_workers == [], "a Blender process started again is not news"
    assert len(client.nthreads()) == 2  # type: ignore[attr-defined]  # the Dask workers were never lost


def test_a_lost_dask_worker_is_one_notice_and_its_frames_render_elsewhere(
        scene: Path, reference: tuple[Path, list[FrameReport]], dask_cli_cluster: str, tmp_path: Path,
        capfd: pytest.CaptureFixture[str]) -> None:
    notes: list[str] = []
    with quiet_dask_logs(), farm_client(scheduler=dask_cli_cluster) as farm:
        farm.wait_for_workers(2, timeout=120)
        pids: dict[str, int] = farm.run(os.getpid)
        killed: list[str] = []

        def kill_its_worker(report: FrameReport) -> None:
            if not killed:
                os.kill(pids[report.worker], signal.SIGKILL)  # the Dask worker process, Blender's parent
                killed.append(report.worker)

        result = render_scene(farm, scene, tmp_path / "frames", settings=SETTINGS, chunk=4, progress=False,
                              on_frame=kill_its_worker, notice=notes.append)
        farm.wait_for_workers(2, timeout=120)  # its nanny starts it again
    assert not result.failed and sorted(result.rendered) == list(range(1, FRAMES + 1))
    assert_same_frames(reference[0], tmp_path / "frames")
    assert result.lost_workers == killed
    assert len(notes) == 1 and f"render worker {killed[0]} left the cluster" in notes[0]
    assert "distributed." not in capfd.readouterr().err, "no Dask log line reaches the terminal"


def test_a_frame_failing_twice_is_reported_and_the_rest_finish(
        client: object, scene: Path, tmp_path: Path) -> None:
    video = tmp_path / "clip.mp4"
    blocked = partial_path(tmp_path / "clip_frames" / frame_name(scene_digest(scene), SETTINGS, 5))
    blocked.mkdir(parents=True)  # Blender cannot save frame 5 over a folder
    result = render_scene(client, scene, video, settings=SETTINGS, chunk=3, progress=False)  # type: ignore[arg-type]
    assert list(result.failed) == [5] and "cannot save" in result.failed[5]
    assert sorted(result.rendered) == [n for n in range(1, FRAMES + 1) if n != 5]
    assert len(result.frames) == FRAMES - 1 and all(path.is_file() for path in result.frames)
    assert result.video is None and not video.exists(), "no video with a frame missing"
    assert "frame 5 failed: " in result.summary()


def test_bad_scenes_and_ranges_fail_before_any_frame(client: object, scene: Path, tmp_path: Path) -> None:
    out = tmp_path / "frames"
    with pytest.raises(RenderError, match=r"outside the scene's frames 1\.\.12"):
        render_scene(client, scene, out, settings=SETTINGS, frames=(10, 20), progress=False)  # type: ignore[arg-type]
    junk = tmp_path / "junk.blend"
    junk.write_bytes(b"this is no blend file")
    with pytest.raises(RenderError, match="Blender cannot open"):
        render_scene(client, junk, out, settings=SETTINGS, progress=False)  # type: ignore[arg-type]
    assert list(out.iterdir()) == []


def test_device_auto_picks_what_blender_finds(client: object, scene: Path, tmp_path: Path) -> None:
    cycles = RenderSettings(engine="cycles", samples=1, resolution=(32, 24), device="auto", threads=1)
    result = render_scene(client, scene, tmp_path / "cycles", settings=cycles, frames=(1, 2),  # type: ignore[arg-type]
                          progress=False)
    (device,) = result.devices
    assert device == "CPU" or device.split(" ")[0] in ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI")
    assert f"device: {device}" in result.summary()
    try:
        optix = render_scene(client, scene, tmp_path / "optix", frames=(1, 1), progress=False,  # type: ignore[arg-type]
                             settings=RenderSettings(engine="cycles", samples=1, resolution=(32, 24), device="optix"))
    except RenderError as exc:  # no NVIDIA GPU here: refused before rendering
        assert "finds no OPTIX device" in str(exc)
        assert not (tmp_path / "optix").exists() or list((tmp_path / "optix").iterdir()) == []
    else:
        assert next(iter(optix.devices)).startswith("OPTIX")


def test_an_unreachable_scheduler_is_an_error(scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # nothing listens here once closed
    assert main(["render", str(scene), "-o", str(tmp_path / "out"), "--scheduler", f"127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: cannot reach the Dask scheduler at tcp://127.0.0.1:") and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_replay_renders_its_mp4_on_the_farm(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capfd: pytest.CaptureFixture[str]) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cli"))
    from test_replay_cli import write_session

    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap", seconds=0.3)
    video = tmp_path / "replay.mp4"
    code = main(["replay", str(session), "--render", str(video), "--frames", "1:4", "--resolution", "64x48",
                 "--workers", "2", "--quiet"])
    captured = capfd.readouterr()
    assert code == 0, captured.err
    assert "4 frames rendered" in captured.out and "on 1 worker" in captured.out, "4 cheap frames: one worker"
    assert "distributed." not in captured.err and "Traceback" not in captured.err
    assert imageio_ffmpeg.count_frames_and_secs(str(video))[0] == 4
    assert len(list((tmp_path / "replay_frames").glob("*.png"))) == 4
    assert not list(tmp_path.glob(".*.blend")), "the scene saved for the workers is removed"
