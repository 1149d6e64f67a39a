"""Reading URDDs: the resources root, one robot's folder and its modules, in both generations.

Format history (per module ``VERSION``; see ``docs/urdd.md``):

- urdf_module 0.0.3, dof_module 0.0.2, chain/connections/bounds 0.0.1: the same in both generations.
- original_meshes_module / plain_meshes_module 0.0.1 (``apollo-resources``): one optional original mesh per link.
- original_meshes_module / plain_meshes_module 0.0.2 (``apollo-rust``, and what we write): a list per link.

A module whose major or minor version is newer than the ones above is refused (its layout may have changed); a
newer patch version is read with a warning in :attr:`ResourcesSubDirectory.warnings`. Only ``urdf_module``,
``dof_module`` and ``chain_module`` are required.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol

from apollo_blender_core.errors import URDDError
from apollo_blender_core.model.loading import load_urdf_robot
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.urdd.chain import Chain
from apollo_blender_core.urdd.schema import (
    MESH_FORMATS,
    MESH_MODULE_FOLDERS,
    MODULE_VERSIONS,
    BoundsModuleJSON,
    ChainModuleJSON,
    ConnectionsModuleJSON,
    DOFModuleJSON,
    URDFModuleJSON,
)
from apollo_blender_core.urdd.urdf_json import urdf_module_to_xml

DEFAULT_ROOT_ENV = "APOLLO_ROBOTS_DIR"
"""Environment variable that overrides :meth:`ResourcesRootDirectory.new_from_default`."""

DEFAULT_ROOT = Path("~/Documents/apollo-resources/robots")
"""The original tools' default resources root."""

REQUIRED_MODULES = ("urdf_module", "dof_module", "chain_module")


def folder_name(robot_name: str) -> str:
    """The folder :func:`~apollo_blender_core.urdd.build_urdd` writes a robot named ``robot_name`` to."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", robot_name).strip("._")
    if not cleaned:
        raise URDDError(f"robot name {robot_name!r} gives an empty folder name; pass name= (CLI: --name)")
    return cleaned


class StringPath(Protocol):
    """A path object of the original toolbox (its ``PathBuf``): ``to_string()`` gives the path."""

    def to_string(self) -> str: ...


def _as_path(path: str | os.PathLike[str] | StringPath) -> Path:
    """A ``Path`` from a str, an ``os.PathLike`` or the original toolbox's ``PathBuf`` (``.to_string()``)."""
    if isinstance(path, str | os.PathLike):
        return Path(path).expanduser()
    to_string = getattr(path, "to_string", None)  # typed as a StringPath, but called with anything at run time
    if callable(to_string):
        return Path(str(to_string())).expanduser()
    raise URDDError(f"expected a folder path, got {type(path).__name__} {path!r}")


def _version_tuple(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.strip().split("."))
    except ValueError:
        return ()


class ResourcesRootDirectory:
    """A folder of URDD robots (``.../robots/``), one subfolder per robot."""

    def __init__(self, path: str | os.PathLike[str] | StringPath) -> None:
        self.directory = _as_path(path)

    def __repr__(self) -> str:
        return f"ResourcesRootDirectory({str(self.directory)!r})"

    @classmethod
    def new_from_default(cls) -> ResourcesRootDirectory:
        """``$APOLLO_ROBOTS_DIR`` if set, else the original tools' ``~/Documents/apollo-resources/robots``."""
        override = os.environ.get(DEFAULT_ROOT_ENV)
        return cls(Path(override) if override else DEFAULT_ROOT)

    # the original toolbox's spelling
    new_from_default_apollo_robots_dir = new_from_default

    def robot_names(self) -> list[str]:
        """Names of the robot folders here (those holding a ``urdf_module``), sorted."""
        if not self.directory.is_dir():
            return []
        return sorted(p.name for p in self.directory.iterdir() if (p / "urdf_module" / "module.json").is_file())

    def get_subdirectory(self, name: str) -> ResourcesSubDirectory:
        """The robot folder ``name``.

        Raises:
            URDDError: the root or the robot folder does not exist.
        """
        if not self.directory.is_dir():
            raise URDDError(
                f"URDD resources root {str(self.directory)!r} does not exist; build one with "
                f"`apollo-blender urdd build ROBOT.urdf -o ROOT` or set ${DEFAULT_ROOT_ENV}"
            )
        folder = self.directory / name
        if not folder.is_dir() and (self.directory / folder_name(name)).is_dir():
            name = folder_name(name)  # build_urdd replaces characters a folder name should not hold
            folder = self.directory / name
        if not folder.is_dir():
            available = ", ".join(self.robot_names()) or "none"
            raise URDDError(f"no robot {name!r} in URDD root {str(self.directory)!r}; robots there: {available}")
        return ResourcesSubDirectory(name, self.directory, folder)


class ResourcesSubDirectory:
    """One robot's URDD folder: ``<root>/<name>/`` with its modules."""

    def __init__(self, name: str, root_directory: Path, directory: Path) -> None:
        self.name = name
        self.root_directory = Path(root_directory)
        self.directory = Path(directory)
        self.warnings: list[str] = []
        for module in REQUIRED_MODULES:
            if not (self.directory / module / "module.json").is_file():
                raise URDDError(
                    f"{str(self.directory)!r} is not a URDD robot folder: {module}/module.json is missing; "
                    "rebuild it with `apollo-blender urdd build`"
                )

    def __repr__(self) -> str:
        return f"ResourcesSubDirectory({self.name!r}, {str(self.directory)!r})"

    # --- modules -----------------------------------------------------------------------------------------------

    def has_module(self, module: str) -> bool:
        return (self.directory / module / "module.json").is_file()

    def module_version(self, module: str) -> str | None:
        """The ``VERSION`` of ``module`` (e.g. ``"mesh_modules/plain_meshes_module"``), or None when absent."""
        version_file = self.directory / module / "VERSION"
        if not version_file.is_file():
            return None
        return version_file.read_text(encoding="utf-8").strip()

    def read_module(self, module: str) -> dict[str, object]:
        """The parsed ``module.json`` of ``module`` (a folder relative to the robot folder).

        Raises:
            URDDError: the file is missing, is not a JSON object, or has a newer major/minor version than we know.
        """
        data: dict[str, object] = self._module_json(module)
        return data

    def _module_json(self, module: str) -> Any:  # a JSON object, read into the TypedDicts of urdd.schema
        path = self.directory / module / "module.json"
        if not path.is_file():
            raise URDDError(f"URDD {self.name!r} has no {module} ({path} is missing)")
        self._check_version(module)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise URDDError(f"{path} is not valid JSON ({exc}); rebuild the URDD") from None
        if not isinstance(data, dict):
            raise URDDError(f"{path} holds a JSON {type(data).__name__}, not an object; rebuild the URDD")
        return data

    def _check_version(self, module: str) -> None:
        version = self.module_version(module)
        known = MODULE_VERSIONS.get(module)
        if version is None or known is None:
            return
        found, ours = _version_tuple(version), _version_tuple(known)
        if not found:
            raise URDDError(f"{module}/VERSION of URDD {self.name!r} holds {version!r}, which is not a version number")
        if found[:2] > ours[:2]:
            raise URDDError(
                f"{module} of URDD {self.name!r} has version {version}, newer than this apollo_blender reads "
                f"({known}); update apollo_blender or rebuild the URDD with `apollo-blender urdd build`"
            )
        if found > ours:
            message = f"{module} of URDD {self.name!r} has version {version} (newer than {known}); read as {known}"
            if message not in self.warnings:
                self.warnings.append(message)

    def to_urdf_module(self) -> URDFModuleJSON:
        module: URDFModuleJSON = self._module_json("urdf_module")
        return module

    def to_dof_module(self) -> DOFModuleJSON:
        module: DOFModuleJSON = self._module_json("dof_module")
        return module

    def to_chain_module(self) -> ChainModuleJSON:
        module: ChainModuleJSON = self._module_json("chain_module")
        return module

    def to_connections_module(self) -> ConnectionsModuleJSON | None:
        if not self.has_module("connections_module"):
            return None
        module: ConnectionsModuleJSON = self._module_json("connections_module")
        return module

    def to_bounds_module(self) -> BoundsModuleJSON | None:
        if not self.has_module("bounds_module"):
            return None
        module: BoundsModuleJSON = self._module_json("bounds_module")
        return module

    @property
    def generation(self) -> str:
        """``"apollo-rust"`` (lists of original meshes per link) or ``"apollo-resources"`` (one per link)."""
        module = MESH_MODULE_FOLDERS["original"]
        if self.has_module(module):
            paths = self._module_json(module).get("link_mesh_relative_paths") or []
            if any(isinstance(entry, str) for entry in paths):
                return "apollo-resources"
            if any(isinstance(entry, list) for entry in paths):
                return "apollo-rust"
        version = self.module_version(module) or self.module_version(MESH_MODULE_FOLDERS["plain"])
        return "apollo-resources" if version == "0.0.1" else "apollo-rust"

    # --- meshes ------------------------------------------------------------------------------------------------

    @cached_property
    def _mesh_modules(self) -> dict[str, Any]:
        modules: dict[str, Any] = {}
        for kind, folder in MESH_MODULE_FOLDERS.items():
            if self.has_module(folder):
                modules[kind] = self._module_json(folder)
        return modules

    def mesh_paths(self, kind: str, link_index: int, *, file_format: str | None = None) -> list[Path]:
        """Absolute mesh files of link ``link_index`` (URDF order) for one mesh ``kind``.

        Args:
            kind: ``"plain"``, ``"convex_hull"``, ``"convex_decomposition"`` or ``"original"``.
            link_index: the link's index in ``urdf_module`` (and in ``Robot.link_names``).
            file_format: ``"glb"``, ``"obj"`` or ``"stl"``; by default the first of these whose files exist
                (originals: whatever was copied). Ignored for ``"original"``.

        Returns:
            The files, in order; empty when the link has none or the module is absent. Paths listed in the module
            whose file is missing are left out.

        Raises:
            URDDError: unknown ``kind`` or ``file_format``, or ``link_index`` out of range.
        """
        if kind not in MESH_MODULE_FOLDERS:
            raise URDDError(f"unknown mesh kind {kind!r}; expected one of {', '.join(MESH_MODULE_FOLDERS)}")
        if file_format is not None and file_format not in MESH_FORMATS:
            raise URDDError(f"unknown mesh format {file_format!r}; expected one of {', '.join(MESH_FORMATS)}")
        module = self._mesh_modules.get(kind)
        if module is None:
            return []
        if kind == "original":
            entries = module.get("link_mesh_relative_paths") or []
            self._check_link_index(link_index, len(entries))
            return self._existing(_as_list(entries[link_index]))
        formats = [file_format] if file_format else list(MESH_FORMATS)
        for fmt in formats:
            entries = module.get(f"{fmt}_link_mesh_relative_paths") or []
            if not entries:
                continue
            self._check_link_index(link_index, len(entries))
            found = self._existing(_as_list(entries[link_index]))
            if found or file_format:
                return found
        return []

    def _existing(self, relative: list[str]) -> list[Path]:
        out = []
        for rel in relative:
            path = self.root_directory / rel
            if path.is_file():
                out.append(path)
        return out

    def _check_link_index(self, link_index: int, n_links: int) -> None:
        if not 0 <= int(link_index) < n_links:
            raise URDDError(f"link index {link_index} out of range: URDD {self.name!r} has {n_links} links")

    # --- robot and chain ---------------------------------------------------------------------------------------

    @cached_property
    def robot(self) -> Robot:
        """:meth:`to_robot`, built once."""
        return self.to_robot()

    def to_robot(self, *, package_paths: Mapping[str, str | os.PathLike[str]] | None = None) -> Robot:
        """The robot model of this URDD (links in ``urdf_module`` order).

        Mesh visuals point at the URDD's own copies of the original meshes where the original-meshes module pairs
        them up unambiguously; other meshes (collision meshes, which a URDD does not copy) keep the URI written in
        the module, resolved with ``package_paths`` and the usual package search. Collision meshes found neither
        way are not counted in ``missing_meshes`` (the URDD was built from them, and keeps convex hulls and
        decompositions in their place): one warning says how many there are.
        """
        module = self.to_urdf_module()
        xml = urdf_module_to_xml(module, mesh_files=self._original_mesh_files(module), source=str(self.directory))
        robot = load_urdf_robot(xml, package_paths=package_paths)
        shown = {visual.geometry.uri for link in robot.links for visual in link.visuals}
        collision_only = [uri for uri in robot.missing_meshes if uri not in shown]
        if collision_only:
            robot.missing_meshes = tuple(uri for uri in robot.missing_meshes if uri in shown)
            robot.warnings = (
                *(w for w in robot.warnings if not any(f"mesh {uri!r}" in w for uri in collision_only)),
                f"URDD {self.name!r}: {len(collision_only)} collision meshes of the URDF are not in the URDD (it "
                "keeps convex hulls and decompositions instead); pass package_paths (CLI: --package-path PKG=DIR) "
                "to load them")
        return robot

    def _original_mesh_files(self, module: URDFModuleJSON) -> dict[tuple[int, int], Path]:
        folder = MESH_MODULE_FOLDERS["original"]
        if not self.has_module(folder):
            return {}
        entries = self._module_json(folder).get("link_mesh_relative_paths") or []
        files: dict[tuple[int, int], Path] = {}
        for link_index, link in enumerate(module.get("links", [])):
            if link_index >= len(entries):
                break
            mesh_visuals = [i for i, v in enumerate(link.get("visual") or ()) if "Mesh" in (v.get("geometry") or {})]
            paths = [self.root_directory / rel for rel in _as_list(entries[link_index])]
            if len(paths) != len(mesh_visuals) or not all(p.is_file() for p in paths):
                continue
            for visual_index, path in zip(mesh_visuals, paths, strict=True):
                files[(link_index, visual_index)] = path
        return files

    def to_chain_numpy(self) -> Chain:
        """The robot as a kinematic :class:`~apollo_blender_core.urdd.chain.Chain` (numpy)."""
        return Chain(self)

    # the original toolbox's other spelling
    to_chain = to_chain_numpy


def _as_list(entry: Any) -> list[str]:
    if entry is None:
        return []
    if isinstance(entry, str):
        return [entry]
    return [str(e) for e in entry if e is not None]


def robot_from_urdd(
    folder: str | os.PathLike[str], *, package_paths: Mapping[str, str | os.PathLike[str]] | None = None
) -> Robot:
    """The :class:`~apollo_blender_core.model.robot.Robot` of a URDD robot folder (``<root>/<name>/``).

    Raises:
        URDDError: the folder is not a readable URDD robot.
    """
    path = Path(folder).expanduser().resolve()
    return ResourcesRootDirectory(path.parent).get_subdirectory(path.name).to_robot(package_paths=package_paths)
