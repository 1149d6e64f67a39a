"""Which robots a replay spawns, and their URDDs (pure): from the session, ``--urdf`` or ``--urdd``.

A session's ``robot_description`` and its attached mesh files are unpacked into a folder named by the content hash
of the description and the attachments. Each robot's URDD is built once into a cache folder named by the hash of
everything the build reads (:func:`~apollo_blender_core.urdd.stamp.input_key`: the URDF text, every mesh URI with
the file it resolved to and that file's content, the URIs left unresolved, the options and versions), so a second
replay of the same robot reuses it and a replay that finds more meshes (``--package-path``) builds anew.
Cache root: ``$APOLLO_BLENDER_CACHE/urdd`` or ``~/.cache/apollo_blender/urdd``.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from apollo_blender_core.errors import ApolloBlenderError, ReplayError
from apollo_blender_core.planning.inputs import RobotDescriptionsLike

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot
    from apollo_blender_core.urdd.chain import Chain

CACHE_ENV = "APOLLO_BLENDER_CACHE"
_COMPLETE = ".complete"


@dataclass
class RobotSource:
    """One robot to replay: the model, its URDD chain (None: meshes straight from the model), where it came from."""

    robot: Robot
    chain: Chain | None
    origin: str
    urdd_path: Path | None = None
    notes: list[str] = field(default_factory=list)


def default_cache_root() -> Path:
    base = os.environ.get(CACHE_ENV) or os.path.join(os.path.expanduser("~"), ".cache", "apollo_blender")
    return Path(base) / "urdd"


def safe_relative_path(uri: str) -> Path | None:
    """``package://pkg/a/b.stl`` -> ``pkg/a/b.stl``; ``file:///x/y.dae`` -> ``_file/x/y.dae``; never escapes."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
    elif uri.startswith("file://"):
        rest = "_file/" + uri[len("file://"):].lstrip("/")
    else:
        rest = "_file/" + uri.lstrip("/")
    parts = [p for p in Path(rest).parts if p not in ("", ".")]
    if not parts or any(p == ".." for p in parts):
        return None
    return Path(*parts)


def unpack_session_robot(xml: str, assets: Mapping[str, bytes], folder: Path) -> tuple[str, dict[str, Path]]:
    """Write the attachments under ``folder``; returns the URDF text (``file://`` URIs pointed at the unpacked
    copies) and the package paths that resolve its ``package://`` URIs there."""
    folder.mkdir(parents=True, exist_ok=True)
    package_paths: dict[str, Path] = {}
    for uri, data in assets.items():
        relative = safe_relative_path(uri)
        if relative is None:
            continue
        target = folder / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists() or target.stat().st_size != len(data):
            target.write_bytes(data)
        if uri.startswith("package://"):
            package_paths[relative.parts[0]] = folder / relative.parts[0]
        elif uri.startswith("file://"):
            xml = xml.replace(uri, f"file://{target}")
    return xml, package_paths


SESSION_FILES = "_session_files"
"""The cache root's folder holding the unpacked attachments of session robots, one folder per content hash."""


def assets_key(xml: str, assets: Mapping[str, bytes]) -> str:
    """Hex digest naming the folder a session robot's attachments are unpacked into: description + attachments."""
    h = hashlib.sha256(xml.encode("utf-8"))
    for uri in sorted(assets):
        h.update(b"\0" + uri.encode("utf-8") + b"\0" + hashlib.sha256(assets[uri]).digest())
    return h.hexdigest()[:20]


def urdd_key(robot: Robot, *, hulls: bool, decomposition: bool) -> str:
    """Hex digest naming a robot's URDD cache folder: the build's input hash (description, resolved and unresolved
    mesh files with their contents, options, versions) and the replay's URDD options."""
    from apollo_blender_core.urdd.read import folder_name
    from apollo_blender_core.urdd.stamp import input_key

    build_inputs = input_key(robot, folder_name(robot.name), decomposition, True)
    return hashlib.sha256(f"{build_inputs};hulls={hulls}".encode()).hexdigest()[:20]


def latest_descriptions(descriptions: list[tuple[int, str]]) -> list[tuple[str, str]]:
    """(name, xml) of the latest description of every distinct robot name, in order of first appearance."""
    latest: dict[str, str] = {}
    for _, xml in descriptions:
        match = re.search(r"<robot\b[^>]*\bname\s*=\s*[\"']([^\"']*)[\"']", xml or "")
        latest[match.group(1) if match else ""] = xml
    return list(latest.items())


def build_cached_urdd(robot: Robot, *, hulls: bool, decomposition: bool,
                      cache_root: Path | None) -> tuple[Chain | None, Path | None, list[str]]:
    """The robot's URDD chain, built once per :func:`urdd_key`; returns (chain or None, folder, notes)."""
    from apollo_blender_core.urdd import ResourcesRootDirectory, build_urdd

    key = urdd_key(robot, hulls=hulls, decomposition=decomposition)
    root = (cache_root or default_cache_root()) / key
    done = root / _COMPLETE
    if not done.is_file():
        root.mkdir(parents=True, exist_ok=True)
        try:
            build_urdd(robot, root, decomposition=decomposition)  # convex hulls are always built
        except ApolloBlenderError as exc:
            return None, None, [f"could not build a URDD for {robot.name!r} ({exc}); meshes come straight from "
                                "the URDF"]
        done.write_text(key)
    try:
        sub = ResourcesRootDirectory(root).get_subdirectory(robot.name)
        return sub.to_chain_numpy(), sub.directory, []
    except ApolloBlenderError as exc:
        return None, None, [f"could not read the cached URDD at {root} ({exc}); meshes come straight from the URDF"]


def _robot_source(robot: Robot, origin: str, *, use_urdd: bool, hulls: bool, decomposition: bool,
                  cache_root: Path | None, problems: list[str]) -> RobotSource:
    """A loaded robot with its cached URDD; its missing meshes and URDD notes go to ``problems``."""
    from apollo_blender_core.urdd.report import robot_missing_meshes_line

    missing = robot_missing_meshes_line(robot)
    if missing is not None:
        problems.append(missing)
    chain, where, notes = (None, None, []) if not use_urdd else build_cached_urdd(
        robot, hulls=hulls, decomposition=decomposition, cache_root=cache_root)
    problems.extend(notes)
    return RobotSource(robot, chain, origin, where, notes)


def robots_for_replay(
    session: RobotDescriptionsLike | None,
    *,
    urdf: str | os.PathLike[str] | None = None,
    urdd: str | os.PathLike[str] | None = None,
    package_paths: Mapping[str, Path] | None = None,
    hulls: bool = False,
    decomposition: bool = False,
    cache_root: Path | None = None,
    use_urdd: bool = True,
    problems: list[str] | None = None,
) -> list[RobotSource]:
    """The robots to spawn: ``--urdd`` > ``--urdf`` > every distinct robot_description in the session.

    A description that is not a URDF is reported in ``problems`` and skipped (the markers still replay); so are
    meshes found neither in the session nor through ``package_paths``, in one line per robot.

    Raises:
        ReplayError / URDFError: an explicit ``urdf``/``urdd`` that cannot be loaded.
    """
    from apollo_blender_core.urdd.robots import load_robot

    problems = problems if problems is not None else []
    spawn = functools.partial(_robot_source, use_urdd=use_urdd, hulls=hulls, decomposition=decomposition,
                              cache_root=cache_root, problems=problems)
    if urdd is not None:
        from apollo_blender_core.urdd import ResourcesRootDirectory

        folder = Path(urdd).expanduser()
        if not folder.is_dir():
            raise ReplayError(f"--urdd {folder} is not a folder; give a URDD robot folder (holding urdf_module/)")
        urdd_chain = ResourcesRootDirectory(folder.parent).get_subdirectory(folder.name).to_chain_numpy()
        return [RobotSource(urdd_chain.robot, urdd_chain, f"URDD {folder}", folder)]
    if urdf is not None:
        path = Path(urdf).expanduser()
        return [spawn(load_robot(path, package_paths=package_paths), f"URDF {path}")]
    descriptions = [] if session is None else list(session.robot_descriptions)
    assets = {} if session is None else session.assets
    sources: list[RobotSource] = []
    for name, xml in latest_descriptions(descriptions):
        folder = (cache_root or default_cache_root()) / SESSION_FILES / assets_key(xml, assets)
        xml_local, session_packages = unpack_session_robot(xml, assets, folder)
        try:
            robot = load_robot(xml_local, package_paths={**session_packages, **dict(package_paths or {})})
        except ApolloBlenderError as exc:
            problems.append(f"the session's robot_description {name!r} is not a usable URDF ({exc}); the robot is "
                            "not replayed. Pass --urdf FILE or --urdd DIR")
            continue
        sources.append(spawn(robot, "session robot_description"))
    if not descriptions:
        problems.append("the session has no robot_description: pass --urdf FILE (with --package-path PKG=DIR) or "
                        "--urdd DIR to replay the robot")
    return sources
