"""The up-to-date stamp of a URDD build: a hash of everything the build reads, so an unchanged rebuild is skipped.

The same hash names the URDD cache folders of a replay, so it covers every input the result depends on: the URDF
text, each mesh URI with the file it resolved to (or that it did not resolve) and that file's bytes, the images a
COLLADA mesh names, the build options and the library versions.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterator
from dataclasses import asdict, fields
from pathlib import Path
from xml.sax.saxutils import unescape

import apollo_blender_core.urdd.decompose as dec
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.urdd.report import BuildReport, SkippedItem, mesh_geometries
from apollo_blender_core.urdd.schema import MESH_MODULE_FOLDERS, MODULE_VERSIONS

BUILD_STAMP = "apollo_blender_build.json"
"""Written last into the robot folder: the hash of the build's inputs, so an unchanged rebuild is skipped."""
BUILD_FORMAT = 2  # bump when what build_urdd writes, or what its stamp holds, changes

# COLLADA <init_from>NAME</init_from> (1.4) or <init_from><ref>NAME</ref></init_from> (1.5)
_INIT_FROM = re.compile(rb"<init_from>\s*(?:<ref>)?\s*([^<]+?)\s*(?:</ref>\s*)?</init_from>")


def collada_images(data: bytes) -> list[str]:
    """The relative image paths a COLLADA file's bytes name, each once (URIs, absolute and climbing paths left
    out: those are never copied beside the mesh)."""
    names: dict[str, None] = {}
    for match in _INIT_FROM.finditer(data):
        name = unescape(match.group(1).decode("utf-8", errors="replace"))
        if name and "://" not in name and not name.startswith(("/", "..")) and "/.." not in name:
            names[name] = None
    return list(names)


def _mesh_inputs(robot: Robot) -> Iterator[bytes]:
    """Each distinct mesh URI of the visuals and collisions with the file it resolved to and that file's content
    hash (or a marker for an unresolved URI), then the same for the images a COLLADA mesh names."""
    for geometry in mesh_geometries(robot):
        yield b"\0uri\0" + str(geometry.uri).encode()
        if geometry.path is None:
            yield b"\0unresolved"
            continue
        path = Path(geometry.path)
        yield b"\0path\0" + str(path).encode()
        try:
            data = path.read_bytes()
        except OSError:
            yield b"\0unreadable"
            continue
        yield hashlib.sha256(data).digest()
        if path.suffix.lower() == ".dae":
            for name in collada_images(data):
                image = path.parent / name
                yield b"\0image\0" + name.encode()
                yield hashlib.sha256(image.read_bytes()).digest() if image.is_file() else b"\0absent"


def input_key(robot: Robot, name: str, decomposition: bool, meshes: bool) -> str:
    """Hash of everything a build reads: URDF text, mesh files (URI, resolved path and bytes, or unresolved),
    COLLADA images, options and versions."""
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
    for part in _mesh_inputs(robot):  # also without mesh files: what resolves decides the report
        digest.update(part)
    return digest.hexdigest()


def _module_files_present(folder: Path) -> bool:
    for module_folder in MESH_MODULE_FOLDERS.values():
        try:
            module = json.loads((folder / module_folder / "module.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        for entries in module.values():
            if not isinstance(entries, list):
                continue
            for entry in entries:
                for rel in [entry] if isinstance(entry, str) else (entry or []):
                    if rel is not None and not (folder.parent / rel).is_file():
                        return False
    return True


def read_stamp(folder: Path, input_key: str) -> BuildReport | None:
    """The report of a previous build with the same inputs whose files are all still there, or None."""
    try:
        stamp = json.loads((folder / BUILD_STAMP).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if stamp.get("input_key") != input_key or not _module_files_present(folder):
        return None
    saved = stamp["report"]
    report = {f.name: saved[f.name] for f in fields(BuildReport) if f.name in saved}
    report.update(directory=folder, skipped=[SkippedItem(**item) for item in saved["skipped"]], seconds={},
                  reused=True)
    return BuildReport(**report)


def write_stamp(folder: Path, input_key: str, report: BuildReport) -> None:
    data = asdict(report)
    data["directory"] = str(report.directory)
    (folder / BUILD_STAMP).write_text(json.dumps({"input_key": input_key, "report": data}, indent=1), encoding="utf-8")
