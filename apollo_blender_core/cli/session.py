"""`apollo-blender` session commands: ``convert`` (any bag -> session), ``info`` (summary of a session or bag),
``session repair`` (complete a truncated file) and ``session extract-assets``."""

from __future__ import annotations

import argparse
import datetime as dt
import json
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from apollo_blender_core.cli.common import add_command_group
from apollo_blender_core.cli.options import (
    JSON,
    OUTPUT,
    PACKAGE_PATH,
    QUIET,
    URDF,
    XACRO_ARG,
    add_positional_alias,
    check_output_path,
    package_paths_of,
    parse_xacro_args,
    require_output,
)

if TYPE_CHECKING:
    from apollo_blender_core.session.reader import Session


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``convert``, ``info`` and ``session {convert,repair,extract-assets}`` to ``subparsers``."""
    add_convert_parser(subparsers)

    info = subparsers.add_parser(
        "info",
        help="summary of a session or bag: topics, rates, duration, robot, joints, attachments, problems",
        description="Read a session or any bag and print its topics (type, count, rate), duration, robot, "
        "joints, TF frames, markers, display topics (every message checked as replay checks it: how many cannot "
        "be shown, and why the first), attachments, the robot's meshes that are neither attached nor found, and the "
        "problems met while reading.",
    )
    info.add_argument("path", metavar="PATH", help="a session, .mcap, .db3, .bag or ROS 2 bag folder")
    PACKAGE_PATH.add(info)
    QUIET.add(info)
    JSON.add(info)
    info.set_defaults(func=run_info)

    _, session_commands = add_command_group(
        subparsers, "session", help="session file tools (convert, repair, extract-assets)", dest="session_command",
        metavar="SESSION_COMMAND",
    )
    add_convert_parser(session_commands)
    repair = session_commands.add_parser(
        "repair",
        help="rewrite a truncated session (recorder killed) as a complete file",
        description="Copy every complete chunk, attachment and metadata record of a damaged MCAP into a new, "
        "complete file with summary and index. The input is left unchanged.",
    )
    repair.add_argument("input", metavar="IN", help="the damaged .mcap")
    output = OUTPUT.add(repair, what="the repaired session to this .mcap file", metavar="OUT.mcap")
    add_positional_alias(repair, "OUT", output)
    QUIET.add(repair)
    repair.set_defaults(func=run_repair)
    extract = session_commands.add_parser(
        "extract-assets",
        help="write a session's embedded meshes and textures into a folder",
        description="Write every attachment under DIR/<scheme>/<path of its URI> (package://pkg/m.dae -> "
        "DIR/package/pkg/m.dae). Unsafe names (.., links) are skipped, never written outside DIR.",
    )
    extract.add_argument("session", metavar="SESSION", help="the session file")
    output = OUTPUT.add(extract, what="the files into this folder", metavar="DIR")
    add_positional_alias(extract, "DIR", output)
    extract.set_defaults(func=run_extract_assets)


def add_convert_parser(subparsers: argparse._SubParsersAction[Any]) -> None:
    """``convert`` (top level, and as ``session convert``)."""
    convert = subparsers.add_parser(
        "convert",
        help="turn any rosbag into a self-contained session file (meshes embedded)",
        description="Read a ROS 1 .bag, a ROS 2 bag folder (sqlite3/mcap, split), a bare .mcap or a session, and "
        "write a session: every topic as CDR (rosbag2 MCAP conventions) plus every mesh and texture file the "
        "robot description needs, attached. The description is the bag's /robot_description or --urdf.",
    )
    convert.add_argument("bag", metavar="BAG", help="the bag (file or ROS 2 bag folder)")
    OUTPUT.add(convert, what="the session to this .mcap file", metavar="SESSION.mcap", required=True)
    URDF.add(convert)
    PACKAGE_PATH.add(convert)
    XACRO_ARG.add(convert)
    convert.add_argument("--meshes", action=argparse.BooleanOptionalAction, default=True,
                         help="embed the robot's meshes and textures (default: yes)")
    QUIET.add(convert)
    JSON.add(convert)
    convert.set_defaults(func=run_convert)


def run_convert(args: argparse.Namespace) -> int:
    from apollo_blender_core.session.convert import convert_bag

    check_output_path(args.output, suffixes=(".mcap",))
    report = convert_bag(
        args.bag,
        args.output,
        urdf=args.urdf,
        package_paths=package_paths_of(args),
        xacro_args=parse_xacro_args(args.xacro_arg),
        embed_meshes=args.meshes,
        progress=not args.quiet,
    )
    if args.json:
        data = asdict(report)
        data["output"] = str(report.output)
        print(json.dumps(data, indent=2))
        return 0
    print(
        f"wrote {report.output}: {report.messages} messages on {len(report.topics)} topics, "
        f"{report.assets} assets ({report.asset_bytes / 1e6:.1f} MB)"
        + (f", robot {report.robot_name!r}" if report.robot_name else "")
    )
    for line in report.mesh_lines:
        print(f"warning: {line}")
    if report.missing_textures:
        print(f"warning: {len(report.missing_textures)} texture/material files not found (first: "
              f"{report.missing_textures[0]})")
    for problem in report.problems:
        print(f"warning: {problem}")
    return 0


def _iso(stamp_ns: int) -> str:
    return dt.datetime.fromtimestamp(stamp_ns / 1e9, tz=dt.timezone.utc).isoformat(timespec="milliseconds")


def robot_meshes(session: Session, package_paths: Mapping[str, Path] | None = None) -> list[dict[str, Any]]:
    """Per robot description (the latest of each robot name): its name, root link, distinct mesh URIs (``total``)
    and those neither attached to the session nor found through ``package_paths`` or the ROS environment
    (``missing``), as a replay would find them. A description that is not a URDF gives ``error`` instead."""
    from apollo_blender_core.errors import ApolloBlenderError
    from apollo_blender_core.planning.replay_robots import latest_descriptions
    from apollo_blender_core.urdd.report import mesh_uris
    from apollo_blender_core.urdd.robots import load_robot

    robots: list[dict[str, Any]] = []
    for name, xml in latest_descriptions(session.robot_descriptions):
        try:
            robot = load_robot(xml, package_paths=package_paths)
        except ApolloBlenderError as exc:
            robots.append({"robot": name, "error": str(exc)})
            continue
        missing = [uri for uri in robot.missing_meshes if uri not in session.assets]
        robots.append({"robot": robot.name, "root_link": str(robot.root_link), "total": len(mesh_uris(robot)),
                       "missing": missing})
    return robots


def session_summary(session: Session, package_paths: Mapping[str, Path] | None = None) -> dict[str, Any]:
    """The facts ``info`` prints, as plain data."""
    from apollo_blender_core.planning.replay_plan import (
        choose_fixed_frame,
        hidden_display_topics,
        message_frame_counts,
        replay_span,
    )
    from apollo_blender_core.planning.scene_plan import display_topics_summary

    traj = session.joint_states
    meshes = robot_meshes(session, package_paths)
    start_ns = np.array([replay_span(session)[0]], dtype=np.int64)
    frames: dict[str, int] = {}
    for event in session.markers:
        frames[str(event.marker.frame_id)] = frames.get(str(event.marker.frame_id), 0) + 1
    fixed = choose_fixed_frame(session.tf, [m["root_link"] for m in meshes if "root_link" in m], None, start_ns,
                               message_frame_counts(session, frames))
    return {
        "path": str(session.path),
        "kind": session.kind,
        "format_version": session.metadata.get("version") if session.is_session else None,
        "library": session.metadata.get("library"),
        "start_ns": session.start_ns,
        "end_ns": session.end_ns,
        "duration_s": session.duration_s,
        "topics": {
            name: {"type": t.type, "count": t.count, "rate_hz": round(t.rate_hz, 3)}
            for name, t in session.topics.items()
        },
        "robot": session.robot_name,
        "robot_descriptions": len(session.robot_descriptions),
        "joint_states": len(traj),
        "joints": traj.names,
        "tf_frames": session.tf.frames,
        "tf_roots": session.tf.roots(),
        "markers": len(session.markers),
        "displays": display_topics_summary(session),
        "fixed_frame": {"frame": fixed.frame, "reason": fixed.reason},
        "hidden_displays": hidden_display_topics(session.displays, session.tf, fixed.frame),
        "header_to_log_s": session.header_to_log_ns / 1e9,
        "attachments": {"count": len(session.assets), "bytes": sum(len(d) for d in session.assets.values())},
        "meshes": meshes,
        "missing_meshes": [uri for robot in meshes for uri in robot.get("missing", [])],
        "problems": session.problems,
    }


def run_info(args: argparse.Namespace) -> int:
    from apollo_blender_core.session.display_reading import DisplayReading
    from apollo_blender_core.session.reader import read_session
    from apollo_blender_core.urdd.report import missing_meshes_line

    session = read_session(args.path, progress=not (args.json or args.quiet),
                           displays=DisplayReading(first_only=True))
    summary = session_summary(session, package_paths_of(args))
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{summary['path']}  ({summary['kind']}" + (
        f", session format v{summary['format_version']}, {summary['library']})" if session.is_session else ")"))
    if session.topics and session.end_ns:
        print(f"  time      {_iso(session.start_ns)} .. {_iso(session.end_ns)}  ({session.duration_s:.3f} s)")
    else:
        print("  time      (no messages)")
    print(f"  topics    {len(session.topics)}")
    if session.topics:
        width = max(len(name) for name in session.topics)
        type_width = max(len(t.type) for t in session.topics.values())
        for name, t in session.topics.items():
            rate = f"{t.rate_hz:9.2f} Hz" if t.rate_hz else "         - "
            print(f"    {name:<{width}}  {t.type:<{type_width}}  {t.count:>8}  {rate}")
    robot = summary["robot"]
    print(f"  robot     {robot or '(no robot_description)'}"
          + (f"  ({summary['robot_descriptions']} description(s))" if summary["robot_descriptions"] else ""))
    joints = summary["joints"]
    if joints:
        shown = ", ".join(joints[:8]) + (f", ... (+{len(joints) - 8})" if len(joints) > 8 else "")
        print(f"  joints    {len(joints)} in {summary['joint_states']} states: {shown}")
    else:
        print("  joints    (no joint states)")
    if summary["tf_frames"]:
        print(f"  tf        {len(summary['tf_frames'])} frames, roots: {', '.join(summary['tf_roots'])}")
    if summary["markers"]:
        print(f"  markers   {summary['markers']}")
    if summary["displays"] or summary["markers"] or summary["tf_frames"]:
        fixed = summary["fixed_frame"]
        print(f"  fixed     {fixed['frame']}  ({fixed['reason']})")
    hidden = summary["hidden_displays"]
    for name, d in summary["displays"].items():
        checked = "all checked" if d["checked"] == d["count"] else f"{d['checked']} checked"
        skipped = f", {d['skipped']} skipped" if d["skipped"] else ""  # the reason is in the problems
        print(f"  display   {name}  {d['count']} messages ({checked}{skipped}), {d['bytes'] / 1e6:.2f} MB -> "
              f"{d['kind']}" + (f" (first shown: {d['first']}" + (f", coloured by {d['color']}" if d["color"] else "")
                                + ")" if d["first"] else ""))
        if name in hidden:
            print(f"    hidden  in fixed frame {summary['fixed_frame']['frame']!r}: {hidden[name]}")
    if abs(session.header_to_log_ns) > 1e9:
        side = "before" if session.header_to_log_ns > 0 else "after"
        print(f"  clock     header stamps lie {abs(session.header_to_log_ns) / 1e9:.3f} s {side} log time "
              "(simulated time or an unsynchronised clock); the session timeline is log time")
    att = summary["attachments"]
    print(f"  attached  {att['count']} files, {att['bytes'] / 1e6:.2f} MB")
    for entry in summary["meshes"]:
        if "error" in entry:
            print(f"  warning: robot_description {entry['robot']!r} is not a usable URDF: "
                  f"{entry['error']}")
            continue
        line = missing_meshes_line(entry["robot"], entry["missing"], entry["total"])
        if line is not None:
            print(f"  warning: {line}")
    for problem in summary["problems"]:
        print(f"  problem   {problem}")
    return 0


def run_repair(args: argparse.Namespace) -> int:
    from apollo_blender_core.session.repair import repair_session

    output = require_output(args, "OUT.mcap")
    report = repair_session(args.input, output, progress=not args.quiet)
    state = "was already complete" if report.complete else "was damaged"
    print(f"{args.input} {state}; wrote {output}: {report.messages} messages on {report.channels} channels, "
          f"{report.attachments} attachments, {report.metadata} metadata records")
    for problem in report.problems:
        print(f"note: {problem}")
    return 0


def run_extract_assets(args: argparse.Namespace) -> int:
    from apollo_blender_core.session.assets import extract_assets
    from apollo_blender_core.session.reader import read_session

    session = read_session(args.session)
    extracted = extract_assets(session.assets, require_output(args, "DIR"))
    print(f"wrote {len(extracted.paths)} files under {extracted.folder}")
    for pkg, folder in sorted(extracted.package_paths.items()):
        print(f"  --package-path {pkg}={folder}")
    for uri, reason in extracted.skipped:
        print(f"warning: skipped {uri!r}: {reason}")
    return 1 if extracted.skipped else 0
