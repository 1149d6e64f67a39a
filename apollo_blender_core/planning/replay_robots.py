"""Which robots a replay spawns, and their URDDs (pure): from the session, ``--urdf`` or ``--urdd``.

A session's ``robot_description`` and its attached mesh files are unpacked into a cache folder named by the
content hash of the description, the attachments and the URDD options, and a URDD is built there once; a second
replay of the same robot reuses it. Cache root: ``$APOLLO_BLENDER_CACHE/urdd`` or ``~/.cache/apollo_blender/urdd``.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apollo_blender_core.errors import ApolloBlenderError, ReplayError

CACHE_ENV = "APOLLO_BLENDER_CACHE"
_COMPLETE = ".complete"


@dataclass
class RobotSource:
    """One robot to replay: the model, its URDD chain (None: meshes straight from the model), where it came from."""

    robot: Any
    chain: Any | None
    origin: str
    urdd_path: Path | None = None
    notes: list[str] = field(default_factory=list)


def default_cache_root() -> Path:
    base = os.environ.get(CACHE_ENV) or os.path.join(os.path.expanduser("~"), ".cache", "apollo_blender")
    return Path(base) / "urdd"


def _safe_relative(uri: str) -> Path | None:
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
        relative = _safe_relative(uri)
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


def content_key(xml: str, assets: Mapping[str, bytes], *, hulls: bool, decomposition: bool) -> str:
    """Hex digest naming a robot's cache folder: description + attachments + URDD options."""
    h = hashlib.sha256(xml.encode("utf-8"))
    for uri in sorted(assets):
        h.update(b"\0" + uri.encode("utf-8") + b"\0" + hashlib.sha256(assets[uri]).digest())
    h.update(f"hulls={hulls};decomposition={decomposition}".encode())
    return h.hexdigest()[:20]


def _robot_names(descriptions: list[tuple[int, str]]) -> list[tuple[str, str]]:
    """(name, xml) of the latest description of every distinct robot name, in order of first appearance."""
    latest: dict[str, str] = {}
    for _, xml in descriptions:
        match = re.search(r"<robot\b[^>]*\bname\s*=\s*[\"']([^\"']*)[\"']", xml or "")
        latest[match.group(1) if match else ""] = xml
    return list(latest.items())


def build_cached_urdd(robot: Any, source: Any, key: str, *, package_paths: Mapping[str, Path] | None,
                      hulls: bool, decomposition: bool, cache_root: Path | None) -> tuple[Any | None, Path | None,
                                                                                              list[str]]:
    """The robot's URDD chain, built once per content ``key``; returns (chain or None, folder, notes)."""
    notes: list[str] = []
    from apollo_blender_core import urdd as urdd_package
    from apollo_blender_core.urdd import ResourcesRootDirectory

    build_urdd: Any = getattr(urdd_package, "build_urdd", None)
    if build_urdd is None:
        notes.append("URDD building is not available in this build; meshes come straight from the URDF")
        return None, None, notes
    root = (cache_root or default_cache_root()) / key
    done = root / _COMPLETE
    if not done.is_file():
        root.mkdir(parents=True, exist_ok=True)
        try:
            build_urdd(source, root, package_paths=dict(package_paths or {}), decomposition=decomposition,
                       **({"hulls": True} if hulls else {}))
        except TypeError:  # a build_urdd without a hulls switch always builds hulls
            build_urdd(source, root, package_paths=dict(package_paths or {}), decomposition=decomposition)
        except ApolloBlenderError as exc:
            notes.append(f"could not build a URDD for {robot.name!r} ({exc}); meshes come straight from the URDF")
            return None, None, notes
        done.write_text(key)
    try:
        sub = ResourcesRootDirectory(root).get_subdirectory(robot.name)
        return sub.to_chain_numpy(), root / robot.name, notes
    except ApolloBlenderError as exc:
        notes.append(f"could not read the cached URDD at {root} ({exc}); meshes come straight from the URDF")
        return None, None, notes


def robots_for_replay(
    session: Any,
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

    A description that is not a URDF is reported in ``problems`` and skipped (the markers still replay).

    Raises:
        ReplayError / URDFError: an explicit ``urdf``/``urdd`` that cannot be loaded.
    """
    from apollo_blender_core.model.robot import load_robot

    problems = problems if problems is not None else []
    if urdd is not None:
        from apollo_blender_core.urdd import ResourcesRootDirectory

        folder = Path(urdd).expanduser()
        if not folder.is_dir():
            raise ReplayError(f"--urdd {folder} is not a folder; give a URDD robot folder (holding urdf_module/)")
        urdd_chain = ResourcesRootDirectory(folder.parent).get_subdirectory(folder.name).to_chain_numpy()
        return [RobotSource(urdd_chain.robot, urdd_chain, f"URDD {folder}", folder)]
    if urdf is not None:
        path = Path(urdf).expanduser()
        robot = load_robot(path, package_paths=package_paths)
        chain: Any
        chain, where, notes = (None, None, []) if not use_urdd else build_cached_urdd(
            robot, path, content_key(robot.urdf_xml + str(path.resolve()), {}, hulls=hulls,
                                     decomposition=decomposition),
            package_paths=package_paths, hulls=hulls, decomposition=decomposition, cache_root=cache_root)
        problems.extend(notes)
        return [RobotSource(robot, chain, f"URDF {path}", where, notes)]
    descriptions = list(getattr(session, "robot_descriptions", []) or [])
    assets: Mapping[str, bytes] = getattr(session, "assets", {}) or {}
    sources: list[RobotSource] = []
    for name, xml in _robot_names(descriptions):
        key = content_key(xml, assets, hulls=hulls, decomposition=decomposition)
        folder = (cache_root or default_cache_root()) / key / "_session_files"
        xml_local, session_packages = unpack_session_robot(xml, assets, folder)
        paths = {**session_packages, **dict(package_paths or {})}
        try:
            robot = load_robot(xml_local, package_paths=paths)
        except ApolloBlenderError as exc:
            problems.append(f"the session's robot_description {name!r} is not a usable URDF ({exc}); the robot is "
                            "not replayed. Pass --urdf FILE or --urdd DIR")
            continue
        if robot.missing_meshes:
            problems.append(f"robot {robot.name!r}: {len(robot.missing_meshes)} meshes are neither attached to the "
                            f"session nor found (first {robot.missing_meshes[0]}); pass --package-path PKG=DIR")
        urdf_file = folder / f"{robot.name or 'robot'}.urdf"
        urdf_file.write_text(xml_local, encoding="utf-8")
        session_chain: Any
        session_chain, where, notes = (None, None, []) if not use_urdd else build_cached_urdd(
            robot, urdf_file, key, package_paths=paths, hulls=hulls, decomposition=decomposition,
            cache_root=cache_root)
        problems.extend(notes)
        sources.append(RobotSource(robot, session_chain, "session robot_description", where, notes))
    if not descriptions:
        problems.append("the session has no robot_description: pass --urdf FILE (with --package-path PKG=DIR) or "
                        "--urdd DIR to replay the robot")
    return sources
