"""``apollo-blender demo``: the whole pipeline on this machine alone, in a couple of minutes.

Stages, each a function that tests can run alone: start the demo publisher (a real UR5e, its markers and TF) and
the recorder as child processes on an isolated loopback-only ROS network, record a session, summarise it with
``apollo-blender info``, replay it into ``scene.blend``, and render ``preview.png`` and ``motion.mp4`` with
Workbench. Child output goes to ``<out>/logs/``; a failed stage prints the tail of its log.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apollo_blender_core.cli.options import OUTPUT, RESOLUTION, SAMPLES, add_alias
from apollo_blender_core.errors import ApolloBlenderError

# Child processes are started through this interpreter, so the demo works from any venv without PATH changes.
_RUN_MAIN = "import sys; from {module} import main; sys.exit(main())"
_DISCOVERY_WAIT_S = 15.0  # the publisher starts its motion once the recorder listens (discovery: up to ~3 s)


class DemoError(ApolloBlenderError):
    """A demo stage that failed; the message names the stage and its log file."""


@dataclass(frozen=True)
class DemoPaths:
    """Where the demo writes its files."""

    out_dir: Path

    @property
    def session(self) -> Path:
        return self.out_dir / "session.mcap"

    @property
    def scene(self) -> Path:
        return self.out_dir / "scene.blend"

    @property
    def preview(self) -> Path:
        return self.out_dir / "preview.png"

    @property
    def video(self) -> Path:
        return self.out_dir / "motion.mp4"

    @property
    def logs(self) -> Path:
        return self.out_dir / "logs"


@dataclass(frozen=True)
class DemoSettings:
    """Knobs of one demo run; the defaults keep a run on 2 cores to a couple of minutes."""

    duration_s: float = 10.0
    preview_resolution: tuple[int, int] = (960, 540)
    video_resolution: tuple[int, int] = (480, 270)
    video_fps: int = 8
    preview_samples: int | None = None
    render: bool = True


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``demo`` to ``subparsers``."""
    parser = subparsers.add_parser(
        "demo",
        help="record a demo robot over loopback ROS 2 and turn it into a .blend, a PNG and an MP4",
        description=(
            "Run the whole pipeline on this machine alone: a demo publisher (a real UR5e from airo-models with "
            "markers and TF) and the recorder talk over an isolated loopback-only ROS 2 network; the recorded "
            "session is replayed into OUT/scene.blend and rendered to OUT/preview.png and OUT/motion.mp4."
        ),
    )
    parser.add_argument("--duration", type=float, default=10.0, metavar="S",
                        help="seconds to record (default: 10, at most 600)")
    output = OUTPUT.add(parser, what="the demo's files into this folder", note="default: ./demo", metavar="DIR",
                        default="demo")
    add_alias(parser, "--out", output)
    parser.add_argument("--no-render", action="store_true", help="stop after writing scene.blend")
    RESOLUTION.add(parser, note="here the preview still's, 960x540 by default; the MP4 is half of it",
                   default=(960, 540))
    parser.add_argument("--fps", type=int, default=8, help="frames per second of the MP4 (default: 8)")
    SAMPLES.add(parser, note="here the preview still's; 1 = fastest")
    parser.set_defaults(func=run_demo_command)


def run_demo_command(args: argparse.Namespace) -> int:
    if not 1.0 <= args.duration <= 600.0:
        raise DemoError(f"--duration {args.duration} is out of range: record between 1 and 600 seconds")
    if args.samples is not None and not 1 <= args.samples <= 4096:
        raise DemoError(f"--samples {args.samples} is out of range: use 1..4096")
    if not 1 <= args.fps <= 120:
        raise DemoError(f"--fps {args.fps} is out of range: use 1..120")
    width, height = args.resolution
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise DemoError(f"--resolution {width}x{height} is out of range: use 16..8192 pixels per side")
    settings = DemoSettings(
        duration_s=args.duration,
        preview_resolution=(width, height),
        video_resolution=(max(16, width // 2 // 2 * 2), max(16, height // 2 // 2 * 2)),  # even sizes for H.264
        video_fps=args.fps,
        preview_samples=args.samples,
        render=not args.no_render,
    )
    run_demo(DemoPaths(Path(args.output)), settings)
    return 0


def run_demo(paths: DemoPaths, settings: DemoSettings, *, log: Callable[[str], None] = print) -> DemoPaths:
    """Run every stage; returns the paths written. Raises :class:`DemoError` naming the stage that failed."""
    from apollo_blender_ros.demo import demo_robot
    from apollo_blender_ros.isolation import loopback_environment

    paths.out_dir.mkdir(parents=True, exist_ok=True)
    paths.logs.mkdir(exist_ok=True)
    # Loopback only, on a domain reserved for this run (even under make or a test, whose domain others may share),
    # set before anything imports rclpy; the children inherit os.environ. ROS logs stay with the demo's logs.
    os.environ.update(loopback_environment(ros_home=str((paths.logs / "ros").resolve())))
    stages: list[tuple[str, Callable[[], object]]] = [
        ("record", lambda: record_session(paths, settings.duration_s)),
        ("summarise", lambda: summarise_session(paths)),
        ("replay", lambda: replay_scene(paths, settings.preview_resolution, settings.preview_samples)),
    ]
    video_jobs: list[_LoggedJob] = []

    def preview_beside_video() -> str:
        # Workbench on software GL renders on one core: the video starts now and uses the other one
        video_jobs.append(start_video(paths, settings.video_resolution, settings.video_fps))
        return render_preview(paths, settings.preview_resolution, settings.preview_samples)

    if settings.render:
        stages += [("preview", preview_beside_video), ("video", lambda: finish_video(paths, video_jobs[0]))]
    check_demo_requirements()
    urdf = demo_robot.find_demo_urdf()
    log(f"apollo-blender demo: robot {urdf.stem} from {demo_robot.DEMO_ROBOT_PACKAGE} ({urdf}), "
        f"ROS domain {os.environ['ROS_DOMAIN_ID']} on loopback only")
    started = time.monotonic()
    try:
        for number, (name, stage) in enumerate(stages, start=1):
            log(f"[{number}/{len(stages)}] {_STAGE_TEXT[name].format(duration=settings.duration_s)} ...")
            stage_started = time.monotonic()
            result = stage()
            detail = f": {result}" if isinstance(result, str) and result and name != "summarise" else ""
            log(f"      done in {time.monotonic() - stage_started:.1f} s{detail}")
            if name == "summarise" and isinstance(result, str):
                log("\n".join("      | " + line for line in result.rstrip().splitlines()))
    finally:
        for job in video_jobs:  # a failed or interrupted stage leaves no render running
            job.kill()
    log(f"\ndemo finished in {time.monotonic() - started:.0f} s. Files:")
    for label, path in _outputs(paths, settings.render):
        log(f"  {label:<9} {path}")
    log("\nNext, try:")
    for command in _next_commands(paths):
        log(f"  {command}")
    return paths


_STAGE_TEXT = {
    "record": "recording {duration:g} s from the demo publisher (robot_description, /joint_states at 100 Hz, "
              "markers, TF)",
    "summarise": "summarising the session (apollo-blender info)",
    "replay": "replaying the session into a Blender scene",
    "preview": "rendering the preview still (Workbench; the video starts alongside)",
    "video": "rendering the motion video (Workbench)",
}


# module -> how to get it, for the preflight check
_REQUIREMENTS = {
    "rclpy": "ROS 2's rclpy: source a ROS 2 distro, or `pip install -r requirements/ros.txt` (make demo does)",
    "sensor_msgs": "ROS 2 message packages: `pip install -r requirements/ros.txt`",
    "visualization_msgs": "ROS 2 message packages: `pip install -r requirements/ros.txt`",
    "bpy": "Blender as a Python module (CPython 3.11): `pip install -r requirements/blender.txt`",
}


def check_demo_requirements() -> None:
    """Raise :class:`DemoError` listing what the demo needs and this Python lacks (checked without importing)."""
    import importlib.util

    missing = [f"{module} ({how})" for module, how in _REQUIREMENTS.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise DemoError(f"the demo needs modules this Python ({sys.executable}) lacks: " + "; ".join(missing))


def _outputs(paths: DemoPaths, rendered: bool) -> list[tuple[str, Path]]:
    outputs = [("session", paths.session), ("scene", paths.scene)]
    if rendered:
        outputs += [("preview", paths.preview), ("video", paths.video)]
    return [*outputs, ("logs", paths.logs)]


def _next_commands(paths: DemoPaths) -> list[str]:
    session = shlex.quote(str(paths.session))
    return [
        f"apollo-blender info {session}",
        f"apollo-blender replay {session} -o my_scene.blend --render my_still.png --engine cycles --samples 32",
        f"apollo-blender replay {session} --render slow.mp4 --speed 0.5",
        f"blender {shlex.quote(str(paths.scene))}   # open the scene in Blender 4.2+",
    ]


def _python_module_command(module: str, *args: str) -> list[str]:
    return [sys.executable, "-c", _RUN_MAIN.format(module=module), *args]


def _cli_command(*args: str) -> list[str]:
    return _python_module_command("apollo_blender_core.cli", *args)


class _LoggedJob:
    """A child process whose stdout and stderr go to a log file; :meth:`finish` waits and checks it."""

    def __init__(self, stage: str, command: Sequence[str], log_path: Path) -> None:
        self.stage, self.log_path = stage, log_path
        self._log = open(log_path, "w", encoding="utf-8")  # closed in finish() or kill()
        self._log.write("$ " + shlex.join(command) + "\n")
        self._log.flush()
        self._process = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT, text=True)

    def finish(self, timeout_s: float) -> None:
        try:
            returncode = self._process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise DemoError(f"stage {self.stage!r} took longer than {timeout_s:.0f} s; see {self.log_path}") from None
        self._log.close()
        if returncode != 0:
            raise DemoError(f"stage {self.stage!r} failed (exit {returncode}):\n{_tail(self.log_path)}\n"
                            f"(full log: {self.log_path})")

    def kill(self) -> None:
        if self._process.poll() is None:
            self._process.kill()
            self._process.wait()
        self._log.close()


def _run_logged(stage: str, command: Sequence[str], log_path: Path, *, timeout_s: float) -> str:
    """Run ``command`` to completion with output into ``log_path``; returns its stdout text."""
    with open(log_path, "w", encoding="utf-8") as log_file:
        log_file.write("$ " + shlex.join(command) + "\n")
        log_file.flush()
        try:
            result = subprocess.run(command, stdout=subprocess.PIPE, stderr=log_file, text=True,
                                    timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            raise DemoError(f"stage {stage!r} took longer than {timeout_s:.0f} s; see {log_path}") from None
        log_file.write(result.stdout)
    if result.returncode != 0:
        raise DemoError(
            f"stage {stage!r} failed (exit {result.returncode}):\n{_tail(log_path)}\n(full log: {log_path})"
        )
    return result.stdout


def _tail(path: Path, lines: int = 15) -> str:
    text = path.read_text(encoding="utf-8", errors="replace").rstrip().splitlines()
    return "\n".join("  " + line for line in text[-lines:])


def _stop(process: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int:
    """SIGINT, then SIGTERM, then SIGKILL, each after ``timeout_s``; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if process.poll() is not None:
            break
        process.send_signal(sig)
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            continue
    return process.wait()


def record_session(paths: DemoPaths, duration_s: float) -> str:
    """Record ``duration_s`` of the demo publisher into ``paths.session`` (publisher + recorder processes).

    The publisher starts first (its description is latched); the recorder stops itself after ``max_duration_s``,
    then the publisher is stopped. Requires an isolated ROS environment in ``os.environ``.
    """
    from apollo_blender_ros.isolation import fastdds_shm_files, remove_stale_fastdds_files

    paths.logs.mkdir(parents=True, exist_ok=True)
    paths.session.unlink(missing_ok=True)
    shm_before = fastdds_shm_files()
    publisher_log = open(paths.logs / "demo_publisher.log", "wb")  # closed in finally
    recorder_log_path = paths.logs / "recorder.log"
    recorder_log = open(recorder_log_path, "wb")
    publisher = subprocess.Popen(
        _python_module_command(
            "apollo_blender_ros.demo.publisher", "--ros-args",
            "-p", f"duration_s:={duration_s + _DISCOVERY_WAIT_S + 5.0:.1f}",
            "-p", f"wait_for_subscriber_s:={_DISCOVERY_WAIT_S:.1f}",
        ),
        stdout=publisher_log, stderr=subprocess.STDOUT,
    )
    recorder: subprocess.Popen[bytes] | None = None
    try:
        recorder = subprocess.Popen(
            _python_module_command(
                "apollo_blender_ros.recorder", "--ros-args",
                "-p", f"output:={paths.session}",
                "-p", f"max_duration_s:={duration_s:.1f}",
            ),
            stdout=recorder_log, stderr=subprocess.STDOUT,
        )
        try:
            recorder_rc = recorder.wait(timeout=duration_s + 90.0)
        except subprocess.TimeoutExpired:
            recorder_rc = _stop(recorder)
        if publisher.poll() is not None and publisher.returncode != 0:
            raise DemoError(f"the demo publisher failed (exit {publisher.returncode}):\n"
                            f"{_tail(paths.logs / 'demo_publisher.log')}")
        if recorder_rc != 0 or not paths.session.is_file():
            raise DemoError(f"the recorder failed (exit {recorder_rc}, session "
                            f"{'written' if paths.session.is_file() else 'missing'}):\n{_tail(recorder_log_path)}")
    finally:
        if recorder is not None and recorder.poll() is None:
            _stop(recorder)
        _stop(publisher)
        publisher_log.close()
        recorder_log.close()
        # Fast DDS leaves shared-memory files behind: remove those of this run that no live process still uses
        remove_stale_fastdds_files(fastdds_shm_files() - shm_before)
    return f"{paths.session} ({_size(paths.session)})"


def summarise_session(paths: DemoPaths) -> str:
    """``apollo-blender info`` of the recorded session, as text."""
    return _run_logged("summarise", _cli_command("info", str(paths.session)), paths.logs / "info.log",
                       timeout_s=120.0)


def _preview_quality(resolution: tuple[int, int], samples: int | None) -> list[str]:
    """The render options of the preview, which the saved scene keeps too (it renders in Blender as the PNG)."""
    width, height = resolution
    return ["--quality", "preview", "--resolution", f"{width}x{height}",
            *(["--samples", str(samples)] if samples is not None else [])]


def replay_scene(paths: DemoPaths, resolution: tuple[int, int] = DemoSettings.preview_resolution,
                 samples: int | None = None) -> str:
    """Replay the session into ``paths.scene`` (``apollo-blender replay``), with the preview's render settings."""
    paths.scene.unlink(missing_ok=True)
    _run_logged("replay", _cli_command("replay", str(paths.session), "-o", str(paths.scene),
                                       *_preview_quality(resolution, samples)),
                paths.logs / "replay.log", timeout_s=600.0)
    _require_file("replay", paths.scene)
    return str(paths.scene)


def render_preview(paths: DemoPaths, resolution: tuple[int, int], samples: int | None = None) -> str:
    """Render the last frame (the tool's whole path drawn) to ``paths.preview``."""
    paths.preview.unlink(missing_ok=True)
    _run_logged(
        "preview",
        _cli_command("replay", str(paths.session), "--render", str(paths.preview), "--frames=-1:-1",
                     *_preview_quality(resolution, samples)),
        paths.logs / "preview.log", timeout_s=600.0,
    )
    _require_file("preview", paths.preview)
    return str(paths.preview)


def start_video(paths: DemoPaths, resolution: tuple[int, int], fps: int) -> _LoggedJob:
    """Start rendering the whole motion to ``paths.video`` (MP4, Workbench) in a child process."""
    paths.video.unlink(missing_ok=True)
    width, height = resolution
    command = _cli_command(
        "replay", str(paths.session), "--render", str(paths.video), "--quality", "draft",
        "--resolution", f"{width}x{height}", "--fps", str(fps),
    )
    return _LoggedJob("video", command, paths.logs / "video.log")


def finish_video(paths: DemoPaths, job: _LoggedJob) -> str:
    """Wait for :func:`start_video`'s job and check its MP4."""
    job.finish(timeout_s=1800.0)
    _require_file("video", paths.video)
    return f"{paths.video} ({_size(paths.video)})"


def render_video(paths: DemoPaths, resolution: tuple[int, int], fps: int) -> str:
    """Render the whole motion to ``paths.video`` (MP4, Workbench)."""
    return finish_video(paths, start_video(paths, resolution, fps))


def _size(path: Path) -> str:
    size = path.stat().st_size
    return f"{size / 1e6:.1f} MB" if size >= 1e6 else f"{size / 1e3:.0f} kB"


def _require_file(stage: str, path: Path) -> None:
    if not path.is_file() or path.stat().st_size == 0:
        raise DemoError(f"stage {stage!r} finished but wrote no {path}")
