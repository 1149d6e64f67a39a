"""Build the Blender extension zip (``apollo-blender addon build``), without Blender.

The zip holds the add-on (``blender/addon/__init__.py`` + ``blender_manifest.toml``) at its root and, in
``vendor/``, ``apollo_blender_core`` plus every runtime dependency copied from the running environment (numpy is
left out: Blender ships its own). Some dependencies are compiled (lxml, zstandard, lz4), so the zip is for this
platform and Python (Blender 4.2 to 5.0 bundle CPython 3.11): the manifest's ``platforms`` says which.
"""

from __future__ import annotations

import importlib.metadata as metadata
import platform
import re
import sys
import zipfile
from pathlib import Path

from apollo_blender_core.errors import ApolloBlenderError

ADDON_DIR = Path(__file__).resolve().parent / "blender" / "addon"
PACKAGE_DIR = Path(__file__).resolve().parent
# Shipped by Blender itself (or not needed inside it).
PROVIDED_BY_BLENDER = {"numpy", "bpy", "setuptools", "pip", "wheel"}
SKIP_SUFFIXES = (".pyc", ".pyo")


def blender_platform() -> str:
    """This machine in the manifest's words: ``linux-x64``, ``linux-arm64``, ``macos-arm64``, ``windows-x64``..."""
    system = {"linux": "linux", "darwin": "macos", "win32": "windows"}.get(sys.platform, sys.platform)
    machine = platform.machine().lower()
    arch = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64", "arm64": "arm64"}.get(machine, machine)
    return f"{system}-{arch}"


def _marker_applies(marker: str) -> bool:
    """Whether an environment marker holds here (extras never: the add-on needs no optional parts)."""
    if "extra" in marker:
        return False
    try:
        from packaging.markers import Marker
    except ImportError:  # without packaging: keep the requirement; a missing one is then skipped by the caller
        return True
    return bool(Marker(marker).evaluate())


def _requirement_names(dist: metadata.Distribution) -> list[str]:
    names = []
    for requirement in dist.requires or []:
        spec, _, marker = requirement.partition(";")
        if marker.strip() and not _marker_applies(marker.strip()):
            continue
        match = re.match(r"\s*([A-Za-z0-9_.\-]+)", spec)
        if match:
            names.append(match.group(1))
    return names


def runtime_distributions(roots: list[str]) -> list[metadata.Distribution]:
    """The installed distributions ``roots`` need at run time (recursively), minus what Blender provides."""
    seen: dict[str, metadata.Distribution] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen or key in PROVIDED_BY_BLENDER:
            continue
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            raise ApolloBlenderError(f"the add-on needs {name!r}, which is not installed here; "
                                     f"pip install {name} and build again") from None
        seen[key] = dist
        todo.extend(_requirement_names(dist))
    return list(seen.values())


def _core_requirements() -> list[str]:
    try:
        return _requirement_names(metadata.distribution("apollo_blender"))
    except metadata.PackageNotFoundError:
        return ["urdf-parser-py", "xacro", "lxml", "trimesh", "pycollada", "rosbags", "mcap", "tqdm"]


def _manifest(version: str, platform_name: str) -> str:
    text = (ADDON_DIR / "blender_manifest.toml").read_text(encoding="utf-8")
    text = re.sub(r'(?m)^version = ".*"$', f'version = "{version}"', text)
    return text.rstrip() + f'\n\nplatforms = ["{platform_name}"]\n'


def build_extension_zip(out_dir: Path, *, version: str | None = None) -> Path:
    """Write ``apollo_blender-<version>-<platform>.zip`` into ``out_dir``; returns its path."""
    if version is None:
        try:
            version = metadata.version("apollo_blender")
        except metadata.PackageNotFoundError:
            version = "0.1.0"
    platform_name = blender_platform()
    out_dir = Path(out_dir).expanduser()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"apollo_blender-{version}-{platform_name}.zip"
    dists = runtime_distributions(_core_requirements())
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("blender_manifest.toml", _manifest(version, platform_name))
        archive.write(ADDON_DIR / "__init__.py", "__init__.py")
        for path in sorted(PACKAGE_DIR.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts and not path.name.endswith(SKIP_SUFFIXES):
                archive.write(path, f"vendor/apollo_blender_core/{path.relative_to(PACKAGE_DIR).as_posix()}")
        for dist in dists:
            for file in dist.files or []:
                relative = Path(str(file))
                if relative.parts and relative.parts[0] == "..":
                    continue  # console scripts and data outside site-packages
                if "__pycache__" in relative.parts or relative.name.endswith(SKIP_SUFFIXES):
                    continue
                source = Path(str(dist.locate_file(file)))
                if source.is_file():
                    archive.write(source, f"vendor/{relative.as_posix()}")
    return target
