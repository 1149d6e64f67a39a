"""The up-to-date stamp of a URDD build: a hash of everything the build reads, so an unchanged rebuild is skipped."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from apollo_blender_core.urdd import decompose as dec
from apollo_blender_core.urdd.report import BuildReport, SkippedItem
from apollo_blender_core.urdd.schema import MESH_MODULE_FOLDERS, MODULE_VERSIONS

BUILD_STAMP = "apollo_blender_build.json"
"""Written last into the robot folder: the hash of the build's inputs, so an unchanged rebuild is skipped."""
BUILD_FORMAT = 1  # bump when what build_urdd writes changes


def input_key(robot: Any, name: str, decomposition: bool, meshes: bool) -> str:
    """Hash of everything a build reads: URDF text, mesh files (path and bytes), options and versions."""
    digest = hashlib.sha256()
    options = {
        "format": BUILD_FORMAT,
        "name": name,
        "meshes": meshes,
        "modules": MODULE_VERSIONS,
        "decomposition": decomposition and dec.library_version() is not None,
        "library": dec.library_version() if decomposition else None,
        "parameters": dec.VHACD_PARAMETERS if decomposition else None,
    }
    digest.update(json.dumps(options, sort_keys=True).encode())
    digest.update(robot.urdf_xml.encode())
    seen: set[Path] = set()
    for link in robot.links:
        for visual in link.visuals:
            path = visual.geometry.path
            if path is None or Path(path) in seen:
                continue
            seen.add(Path(path))
            digest.update(str(path).encode())
            try:
                digest.update(Path(path).read_bytes())
            except OSError:
                digest.update(b"<unreadable>")
    return digest.hexdigest()


def read_stamp(folder: Path, input_key: str) -> BuildReport | None:
    """The report of a previous build with the same inputs whose files are all still there, or None."""
    try:
        stamp = json.loads((folder / BUILD_STAMP).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if stamp.get("input_key") != input_key:
        return None
    for module_folder in MESH_MODULE_FOLDERS.values():
        try:
            module = json.loads((folder / module_folder / "module.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        for entries in module.values():
            if not isinstance(entries, list):
                continue
            for entry in entries:
                for rel in [entry] if isinstance(entry, str) else (entry or []):
                    if rel is not None and not (folder.parent / rel).is_file():
                        return None
    report = stamp["report"]
    return BuildReport(
        name=report["name"],
        directory=folder,
        n_links=report["n_links"],
        num_dofs=report["num_dofs"],
        plain_links=report["plain_links"],
        hull_links=report["hull_links"],
        decomposition_links=report["decomposition_links"],
        decomposition_pieces=report["decomposition_pieces"],
        cache_hits=report["cache_hits"],
        cache_misses=report["cache_misses"],
        decomposition=report["decomposition"],
        skipped=[SkippedItem(**item) for item in report["skipped"]],
        warnings=list(report["warnings"]),
        reused=True,
    )


def write_stamp(folder: Path, input_key: str, report: BuildReport) -> None:
    data = asdict(report)
    data["directory"] = str(report.directory)
    (folder / BUILD_STAMP).write_text(json.dumps({"input_key": input_key, "report": data}, indent=1), encoding="utf-8")
