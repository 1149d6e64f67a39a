"""``apollo-blender live``: mirror a running robot without a window, optionally recording it.

The same engine the Blender panel steps (:mod:`.engine`), stepped here by a loop at ``--rate``. With ``-o`` the
live view is applied to a scene (bpy as a module) each step; at the end, a recording is keyed into that scene as
``apollo-blender replay`` keys the session file (the live objects make room for it), and the scene is saved.
This module imports rclpy and bpy only when the command runs, so ``--help`` works without either.
"""

from __future__ import annotations

import argparse
import importlib.util
import signal
import sys
import time
from pathlib import Path
from typing import Any

from apollo_blender_core.cli.options import (
    FIXED_FRAME,
    OUTPUT,
    PACKAGE_PATH,
    check_output_path,
    package_paths_of,
    topic_names,
)
from apollo_blender_core.errors import ApolloBlenderError
from apollo_blender_ros.live import DISCOVERY_RANGES
from apollo_blender_ros.pacing import Pacer
from apollo_blender_ros.topics import LIVE_TOPICS, describe_topics

STATUS_PERIOD_S = 5.0


class LiveError(ApolloBlenderError):
    """A live run that cannot start (bad option, missing rclpy or bpy)."""


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``live`` to ``subparsers``."""
    p = subparsers.add_parser(
        "live",
        help="mirror a running ROS 2 robot (headless), record it and key the recording into a .blend",
        description="Mirror a running robot: robot_description, joint states, TF, markers and displays, newest "
                    "first, as the "
                    "Blender panel (View3D > Sidebar > ROS 2) shows them. --record writes the session file the "
                    "recorder would; with -o the recorded span is keyed into the scene exactly as "
                    "'apollo-blender replay' keys that file (without --record, -o saves the last live pose).",
        epilog="examples:\n"
               "  apollo-blender live --duration 10 --record run.mcap -o run.blend\n"
               "  apollo-blender live --topics /joint_states,/robot_description --package-path ur_description=./ur",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--duration", type=float, metavar="S",
                   help="seconds to mirror, counted from the first message (default: until Ctrl-C)")
    OUTPUT.add(p, what="the scene to this .blend file", note="needs bpy", metavar="SCENE.blend")
    p.add_argument("--record", metavar="SESSION.mcap", help="record every message into this session file")
    p.add_argument("--topics", nargs="+", default=[], metavar="TOPIC[,TOPIC...]",
                   help=f"topics to mirror, separated by commas as --displays takes them "
                        f"(default: {describe_topics(LIVE_TOPICS)})")
    PACKAGE_PATH.add(p)
    p.add_argument("--domain-id", type=int, metavar="N", help="ROS domain (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--discovery-range", choices=DISCOVERY_RANGES, default="localhost",
                   help="how far discovery reaches (default: localhost)")
    FIXED_FRAME.add(p, note="default: the TF root")
    p.add_argument("--rate", type=float, default=60.0, metavar="HZ", help="steps per second (default: 60)")
    p.set_defaults(func=run_live)


def _check_args(args: argparse.Namespace) -> None:
    if args.duration is not None and not args.duration > 0:
        raise LiveError(f"--duration must be positive seconds, got {args.duration}")
    if not 1.0 <= args.rate <= 1000.0:
        raise LiveError(f"--rate {args.rate} is out of range: use 1..1000 steps per second")
    if args.record and not str(args.record).endswith(".mcap"):
        raise LiveError(f"--record must name a .mcap session file, got {args.record!r}")
    if importlib.util.find_spec("rclpy") is None:
        raise LiveError(f"live needs ROS 2's rclpy, which this Python ({sys.executable}) lacks: source a ROS 2 "
                        "distro or `pip install -r requirements/ros.txt`")
    if args.output and importlib.util.find_spec("bpy") is None:
        raise LiveError("-o needs Blender as a Python module (bpy): `pip install -r requirements/blender.txt`")


def topics_of(args: argparse.Namespace) -> list[str]:
    """``--topics /a,/b``; the old ``--topics /a /b`` still works and says so once."""
    if len(args.topics) > 1:
        print("note: --topics A B is now --topics A,B", file=sys.stderr)
    return topic_names(",".join(args.topics))


def run_live(args: argparse.Namespace) -> int:
    """The ``live`` command: returns the exit code."""
    if args.output:
        check_output_path(args.output, suffixes=(".blend",))
    _check_args(args)
    package_paths = package_paths_of(args)
    from apollo_blender_ros.live.engine import LiveEngine, LiveSettings

    settings = LiveSettings(domain_id=args.domain_id, discovery_range=args.discovery_range,
                            topics=tuple(topics_of(args)), package_paths=package_paths, fixed_frame=args.fixed_frame)
    engine = LiveEngine(settings, log=lambda line: print(line, file=sys.stderr, flush=True))
    view = None
    if args.output:
        import bpy

        from apollo_blender_core.blender.live import LiveView

        bpy.ops.wm.read_factory_settings(use_empty=True)
        view = LiveView()
    recorded: Path | None = None
    engine.connect()
    try:
        if args.record:
            engine.start_recording(args.record)
        mirror_until_done(engine, view, duration_s=args.duration, rate_hz=args.rate)
    finally:
        if engine.recording is not None:
            recorded = engine.stop_recording()
        if view is not None and recorded is None:  # the last live pose, with the robot if it is still building
            engine.mirror.builder.wait(60.0)
            view.apply(engine.step(camera=view.picture_camera()))
        engine.close()
        for line in engine.mirror.displays.skipped_lines():
            print(f"warning: {line}", file=sys.stderr)
    if view is not None:
        from apollo_blender_core.blender.scene import save_blend

        if recorded is not None:
            from apollo_blender_core.replay import replay_to_scene

            view.remove()
            result = replay_to_scene(recorded, new_file=False, package_paths=package_paths)
            print(result.summary())
        save_blend(Path(args.output))
        print(f"wrote {args.output}")
    if recorded is not None:
        print(f"recorded {recorded}")
    return 0


def mirror_until_done(engine: Any, view: Any, *, duration_s: float | None, rate_hz: float) -> None:
    """Step ``engine`` (and apply to ``view``) at ``rate_hz`` until ``duration_s`` after the first message,
    Ctrl-C or SIGTERM."""
    stop: list[str] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, _frame: stop.append("SIGTERM"))
    period = 1.0 / rate_hz
    started = time.monotonic()
    pacer = Pacer(period)
    next_status = started + STATUS_PERIOD_S
    first: float | None = None
    try:
        while not stop:
            frame = engine.step(camera=None if view is None else view.picture_camera())
            if view is not None:
                view.apply(frame)
            now = time.monotonic()
            if first is None and frame.taken:
                first = now
            if duration_s is not None and first is not None and now - first >= duration_s:
                break
            if now >= next_status:
                next_status += STATUS_PERIOD_S
                print(status_text(engine, now - started), file=sys.stderr, flush=True)
            pacer.wait()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)


def status_text(engine: Any, elapsed_s: float) -> str:
    """``live 5.0 s | 1030 msg/s | latency 2.1 ms | dropped 0 | recording run.mcap``."""
    status = engine.status()
    latency = "-" if status.latency_ms is None else f"{status.latency_ms:.1f} ms"
    parts = [f"live {elapsed_s:.1f} s", f"{status.messages_per_s:.0f} msg/s", f"latency {latency}",
             f"received {status.received}", f"dropped {status.dropped}"]
    if status.recording is not None:
        parts.append(f"recording {status.recording.name}")
    return " | ".join(parts)
