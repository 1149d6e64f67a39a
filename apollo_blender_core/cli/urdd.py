"""`apollo-blender urdd`: build a URDD from a URDF (``build``) and describe one (``info``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apollo_blender_core.cli.common import add_command_group
from apollo_blender_core.cli.options import (
    DECOMPOSITION,
    JSON,
    OUTPUT,
    PACKAGE_PATH,
    QUIET,
    VERBOSE,
    WORKERS,
    XACRO_ARG,
    add_alias,
    check_output_path,
    package_paths_of,
    parse_xacro_args,
)

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``urdd build`` and ``urdd info`` to ``subparsers``."""
    _, commands = add_command_group(
        subparsers, "urdd", help="build and inspect URDDs (robot description directories)", dest="urdd_command",
        metavar="URDD_COMMAND",
    )

    build = commands.add_parser(
        "build",
        help="write the URDD of a URDF/xacro: modules, plain meshes, convex hulls and decompositions",
        description="Write <ROOT>/<NAME>/ with the URDF, DoF, chain, connections and bounds modules and the "
        "original, plain, convex-hull and convex-decomposition mesh modules (STL, OBJ, GLB), in the layout "
        "apollo-toolbox-py reads. Decompositions are cached by mesh content; an unchanged rebuild returns at once.",
    )
    build.add_argument("source", metavar="URDF", help="a .urdf/.xml/.xacro file")
    OUTPUT.add(build, what="the URDD into this resources root", metavar="ROOT", required=True)
    build.add_argument("--name", help="robot folder name (default: the URDF's <robot name>)")
    PACKAGE_PATH.add(build)
    XACRO_ARG.add(build)
    DECOMPOSITION.add(build, note="default: yes", default=True)
    build.add_argument("--meshes", action=argparse.BooleanOptionalAction, default=True,
                       help="write the mesh modules; --no-meshes writes the kinematic modules only (default: yes)")
    add_alias(build, "--jobs", WORKERS.add(build, note="here the decomposition's"))
    cache = build.add_argument("--decomposition-cache", default=None, metavar="DIR",
                               help="where decompositions are cached by mesh content (default: the user cache)")
    add_alias(build, "--cache-dir", cache)
    no_cache = build.add_argument("--no-decomposition-cache", action="store_true",
                                  help="do not read or write the decomposition cache")
    add_alias(build, "--no-cache", no_cache)
    build.add_argument("--force", action="store_true", help="rebuild even if the folder is up to date")
    add_alias(build, "--no-progress", QUIET.add(build))
    VERBOSE.add(build)
    JSON.add(build)
    build.set_defaults(func=run_build)

    info = commands.add_parser(
        "info",
        help="describe a URDD robot folder (or list the robots of a resources root)",
        description="Print a URDD robot's name, generation, links, DoFs, module versions and mesh counts; "
        "given a resources root, list its robots.",
    )
    info.add_argument("directory", metavar="DIR", help="a URDD robot folder (<root>/<name>) or a resources root")
    JSON.add(info)
    info.set_defaults(func=run_info)


def run_build(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from apollo_blender_core.urdd import build_urdd

    check_output_path(args.output, kind="folder")
    cache: str | bool = False if args.no_decomposition_cache else (args.decomposition_cache or True)
    source: str | Robot = args.source
    xacro_args = parse_xacro_args(args.xacro_arg)
    if xacro_args:
        from apollo_blender_core.model.loading import load_urdf_robot

        source = load_urdf_robot(args.source, package_paths=package_paths_of(args), xacro_args=xacro_args)
    report = build_urdd(
        source,
        args.output,
        package_paths=package_paths_of(args),
        name=args.name,
        decomposition=args.decomposition,
        jobs=args.workers,
        progress=not args.quiet,
        cache_dir=cache,
        force=args.force,
        meshes=args.meshes,
    )
    if args.json:
        data = asdict(report)
        data["directory"] = str(report.directory)
        print(json.dumps(data, indent=2))
    else:
        print(report.summary(verbose=args.verbose))
    return 0


def run_info(args: argparse.Namespace) -> int:
    from apollo_blender_core.errors import URDDError
    from apollo_blender_core.urdd import MESH_MODULE_FOLDERS, ResourcesRootDirectory

    folder = Path(args.directory).expanduser().resolve()
    if not folder.is_dir():
        raise URDDError(f"{str(folder)!r} is not a folder; pass a URDD robot folder or a resources root")
    if not (folder / "urdf_module" / "module.json").is_file():
        names = ResourcesRootDirectory(folder).robot_names()
        if not names:
            raise URDDError(f"{str(folder)!r} is not a URDD robot folder (no urdf_module) and holds no URDD robots")
        if args.json:
            print(json.dumps({"root": str(folder), "robots": names}))
        else:
            print(f"resources root {folder}: {len(names)} robots")
            for name in names:
                print(f"  {name}")
        return 0
    sub = ResourcesRootDirectory(folder.parent).get_subdirectory(folder.name)
    chain = sub.to_chain_numpy()
    versions = {}
    for module in ("urdf_module", "dof_module", "chain_module", "connections_module", "bounds_module",
                   *MESH_MODULE_FOLDERS.values()):
        version = sub.module_version(module)
        if version is not None:
            versions[module] = version
    n_links = len(chain.link_names)
    meshes = {
        kind: sum(len(sub.mesh_paths(kind, i)) for i in range(n_links))
        for kind in MESH_MODULE_FOLDERS
        if sub.has_module(MESH_MODULE_FOLDERS[kind])
    }
    dof_joints = [chain.joint_names[j] for j in chain.dof_module.dof_idx_to_joint_idx_mapping]
    data: dict[str, Any] = {
        "name": sub.name,
        "robot_name": chain.urdf_module["name"],
        "directory": str(sub.directory),
        "generation": sub.generation,
        "links": n_links,
        "joints": len(chain.joint_names),
        "num_dofs": chain.num_dofs,
        "dof_joints": dof_joints,
        "module_versions": versions,
        "mesh_files": meshes,
        "warnings": sub.warnings,
    }
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    print(f"URDD {sub.name} (robot {data['robot_name']!r}, {sub.generation} generation) at {sub.directory}")
    print(f"  {n_links} links, {data['joints']} joints, {chain.num_dofs} DoFs: {', '.join(dof_joints)}")
    print("  modules: " + ", ".join(f"{m} {v}" for m, v in versions.items()))
    print("  mesh files: " + ", ".join(f"{kind} {count}" for kind, count in meshes.items()))
    for warning in sub.warnings:
        print(f"  warning: {warning}")
    return 0
