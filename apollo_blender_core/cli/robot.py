"""`apollo-blender robot`: inspect a robot model (``info``) and evaluate forward kinematics (``fk``)."""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from typing import TYPE_CHECKING, Any

from apollo_blender_core.cli.common import (
    add_command_group,
    add_json_argument,
    add_robot_source_arguments,
    add_verbose_argument,
    load_robot_from_args,
)
from apollo_blender_core.errors import KinematicsError

if TYPE_CHECKING:
    import numpy.typing as npt

    from apollo_blender_core.model.robot import Robot


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``robot info`` and ``robot fk`` to ``subparsers``."""
    _, robot_commands = add_command_group(
        subparsers, "robot", help="inspect a robot model (URDF, xacro or URDD)", dest="robot_command",
        metavar="ROBOT_COMMAND",
    )
    common = argparse.ArgumentParser(add_help=False)
    add_robot_source_arguments(common)
    add_json_argument(common)

    info = robot_commands.add_parser(
        "info",
        parents=[common],
        help="summary: links, joints by type, DoFs with limits, missing meshes, warnings",
        description="Load a robot and print its name, links, joints by type, degrees of freedom with their "
        "limits, the meshes that could not be found and the loader's warnings.",
    )
    info.add_argument("--tree", action="store_true", help="also print the kinematic tree, root first")
    add_verbose_argument(info)
    info.set_defaults(func=run_info)

    fk = robot_commands.add_parser(
        "fk",
        parents=[common],
        help="forward kinematics: link poses for a configuration",
        description="Print the pose of every link (or of --link) in the root link's frame: position in metres, "
        "orientation as a quaternion (x, y, z, w) and as roll-pitch-yaw in radians (as in URDF).",
    )
    fk.add_argument(
        "--q",
        nargs="+",
        default=[],
        metavar="VALUE",
        help="joint values: either num_dofs numbers in DoF order, or NAME=VALUE pairs (the other DoFs at 0, "
        "or at their nearest limit when 0 is outside it); radians / metres",
    )
    fk.add_argument("--link", action="append", default=[], metavar="LINK", help="only this link; repeatable")
    fk.set_defaults(func=run_fk)


def _limit(value: float) -> str:
    return "unlimited" if not math.isfinite(value) else f"{value:.6g}"


def robot_summary(robot: Robot) -> dict[str, Any]:
    """The facts ``robot info`` prints, as plain JSON-ready data."""
    joints_by_type = Counter(joint.type for joint in robot.joints)
    return {
        "name": robot.name,
        "source": str(robot.source_path) if robot.source_path else None,
        "root_link": robot.root_link,
        "links": list(robot.link_names),
        "joints_by_type": dict(sorted(joints_by_type.items())),
        "joints": [
            {"name": joint.name, "type": joint.type, "parent": joint.parent, "child": joint.child}
            for joint in robot.joints
        ],
        "mimic_joints": {
            joint.name: {"joint": joint.mimic.joint, "multiplier": joint.mimic.multiplier, "offset": joint.mimic.offset}
            for joint in robot.joints
            if joint.mimic is not None
        },
        "dofs": [
            {"name": name, "lower": float(lower), "upper": float(upper)}
            for name, lower, upper in zip(robot.dof_names, robot.lower, robot.upper, strict=True)
        ],
        "missing_meshes": list(robot.missing_meshes),
        "warnings": list(robot.warnings),
    }


def run_info(args: argparse.Namespace) -> int:
    from apollo_blender_core.model.urdf import condense_warnings

    robot = load_robot_from_args(args)
    summary = robot_summary(robot)
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=True))
        return 0
    lines = [
        f"robot {summary['name']}" + (f"  ({summary['source']})" if summary["source"] else ""),
        f"links: {len(robot.links)} (root: {robot.root_link})",
        "joints: " + str(len(robot.joints)) + " ("
        + ", ".join(f"{count} {kind}" for kind, count in summary["joints_by_type"].items()) + ")",
    ]
    if summary["mimic_joints"]:
        lines.append(f"mimic joints: {len(summary['mimic_joints'])}")
        for name, mimic in summary["mimic_joints"].items():
            lines.append(f"  {name} = {mimic['multiplier']:g} * {mimic['joint']} + {mimic['offset']:g}")
    lines.append(f"degrees of freedom: {robot.num_dofs}")
    width = max((len(name) for name in robot.dof_names), default=0)
    for name, lower, upper in zip(robot.dof_names, robot.lower, robot.upper, strict=True):
        lines.append(f"  {name:<{width}}  [{_limit(float(lower))}, {_limit(float(upper))}]")
    if getattr(args, "tree", False):
        lines.append("tree:")
        lines.extend(f"  {line}" for line in tree_lines(robot))
    lines.append(f"missing meshes: {len(robot.missing_meshes)}")
    lines.extend(f"  {uri}" for uri in robot.missing_meshes)
    lines.append(f"warnings: {len(robot.warnings)}")
    lines.extend(f"  {warning}" for warning in condense_warnings(robot.warnings, verbose=args.verbose))
    print("\n".join(lines))
    return 0


def tree_lines(robot: Robot) -> list[str]:
    """The kinematic tree as indented lines: ``link`` then ``-- joint (type) -> child`` below it."""
    lines: list[str] = [robot.root_link]
    stack = [(joint, 1) for joint in reversed(robot.child_joints(robot.root_link))]
    while stack:
        joint, depth = stack.pop()
        lines.append(f"{'  ' * depth}{joint.child}  <- {joint.name} ({joint.type})")
        stack.extend((child, depth + 1) for child in reversed(robot.child_joints(joint.child)))
    return lines


def parse_configuration(robot: Robot, tokens: list[str]) -> npt.NDArray[Any]:
    """``--q`` tokens (all numbers in DoF order, or all ``NAME=VALUE``) -> ``q (num_dofs,)``."""
    import numpy as np

    q = robot.zero_configuration()
    if not tokens:
        return q
    if all("=" in token for token in tokens):
        for token in tokens:
            name, _, text = token.partition("=")
            q[robot.dof_index(name.strip())] = _number(text, token)
        return q
    if any("=" in token for token in tokens):
        raise KinematicsError("--q mixes NAME=VALUE pairs and plain numbers; use one form")
    if len(tokens) != robot.num_dofs:
        raise KinematicsError(
            f"--q got {len(tokens)} values but robot {robot.name!r} has {robot.num_dofs} DoFs "
            f"({', '.join(robot.dof_names)}); give all of them or use NAME=VALUE"
        )
    return np.array([_number(token, token) for token in tokens])


def _number(text: str, token: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise KinematicsError(f"--q value {token!r} is not a number") from None


def run_fk(args: argparse.Namespace) -> int:
    from apollo_blender_core.model.transforms import matrix_to_quaternion, matrix_to_rpy

    robot = load_robot_from_args(args)
    q = parse_configuration(robot, args.q)
    poses = robot.fk(q)
    names = args.link or list(robot.link_names)
    rows = []
    for name in names:
        T = poses[robot.link_index(name)]
        rows.append(
            {
                "link": name,
                "xyz": [float(v) for v in T[:3, 3]],
                "quaternion_xyzw": [float(v) for v in matrix_to_quaternion(T[:3, :3])],
                "rpy": [float(v) for v in matrix_to_rpy(T[:3, :3])],
            }
        )
    if args.json:
        print(json.dumps({"robot": robot.name, "q": dict(zip(robot.dof_names, map(float, q), strict=True)),
                          "poses": rows}, indent=2))
        return 0
    print(f"robot {robot.name}, q = [{', '.join(f'{v:.6g}' for v in q)}]")
    width = max(len(row["link"]) for row in rows)
    print(f"{'link':<{width}}  {'x':>10} {'y':>10} {'z':>10}   {'qx':>9} {'qy':>9} {'qz':>9} {'qw':>9}   "
          f"{'roll':>9} {'pitch':>9} {'yaw':>9}")
    for row in rows:
        xyz = " ".join(f"{v:10.6f}" for v in row["xyz"])
        quat = " ".join(f"{v:9.6f}" for v in row["quaternion_xyzw"])
        rpy = " ".join(f"{v:9.6f}" for v in row["rpy"])
        print(f"{row['link']:<{width}}  {xyz}   {quat}   {rpy}")
    return 0
