"""``apollo-blender addon build``: the Blender extension zips, one per platform, without Blender.

Each zip follows Blender's extension layout (the ``--split-platforms`` model of ``blender_ext.py build``): the
add-on (``addon/__init__.py``) and ``blender_manifest.toml`` at the root, and in ``wheels/`` the wheels
that the manifest lists, which Blender installs when the extension is enabled:

- ``apollo_blender_core`` as a pure wheel written here from this package's files;
- its run-time dependencies, the versions installed here, as the unmodified wheels pip downloads for Blender's
  CPython 3.11 (Blender 4.2 to 5.0) and the zip's platform. A pure dependency published only as source is built
  into a wheel by pip.

numpy is left out (Blender ships it) and so is scipy (only URDD builds use it, for convex hulls, and they skip
hulls without it).
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import importlib.metadata as metadata
import platform
import re
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apollo_blender_core.cli.options import OUTPUT
from apollo_blender_core.errors import ApolloBlenderError

PACKAGE_DIR = Path(__file__).resolve().parents[1]
ADDON_DIR = PACKAGE_DIR / "addon"
CORE_DISTRIBUTION = "apollo_blender"
BLENDER_PYTHON = "3.11"
# Blender's platform names -> pip's platform tags (Blender 4.2 needs glibc 2.28 and macOS 11.2) and the values
# of the environment markers that select dependencies per platform.
PLATFORM_TAGS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "macos-arm64": ("macosx_11_0_arm64",),
    "windows-x64": ("win_amd64",),
}
PLATFORM_MARKERS = {
    "linux-x64": {"sys_platform": "linux", "platform_system": "Linux", "platform_machine": "x86_64",
                  "os_name": "posix"},
    "macos-arm64": {"sys_platform": "darwin", "platform_system": "Darwin", "platform_machine": "arm64",
                    "os_name": "posix"},
    "windows-x64": {"sys_platform": "win32", "platform_system": "Windows", "platform_machine": "AMD64",
                    "os_name": "nt"},
}
# numpy comes with Blender; scipy only serves URDD convex hulls; packaging only this build.
NOT_BUNDLED = {"numpy", "scipy", "packaging"}
SKIP_SUFFIXES = (".pyc", ".pyo")


def blender_platform() -> str:
    """This machine in the manifest's words: ``linux-x64``, ``linux-arm64``, ``macos-arm64``, ``windows-x64``..."""
    system = {"linux": "linux", "darwin": "macos", "win32": "windows"}.get(sys.platform, sys.platform)
    machine = platform.machine().lower()
    arch = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64", "arm64": "arm64"}.get(machine, machine)
    return f"{system}-{arch}"


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def runtime_requirements(platform_name: str) -> list[str]:
    """``name==version`` of every distribution the add-on needs on ``platform_name``, from what is installed here.

    The core's requirements and theirs, recursively, with environment markers evaluated for Blender's Python on
    that platform; extras are never followed. One not installed here (needed on another platform only, such as
    colorama on Windows) keeps its requirement's version range; its own requirements are not followed.

    Raises:
        ApolloBlenderError: apollo_blender itself is not installed.
    """
    from packaging.requirements import Requirement

    environment = {**PLATFORM_MARKERS[platform_name], "python_version": BLENDER_PYTHON,
                   "python_full_version": f"{BLENDER_PYTHON}.0", "implementation_name": "cpython",
                   "platform_python_implementation": "CPython", "extra": ""}
    pins: dict[str, str] = {}
    todo = list(_distribution(CORE_DISTRIBUTION).requires or [])
    while todo:
        requirement = Requirement(todo.pop())
        key = _canonical(requirement.name)
        if key in pins or key in NOT_BUNDLED:
            continue
        if requirement.marker is not None and not requirement.marker.evaluate(environment):
            continue
        try:
            dist = metadata.distribution(requirement.name)
        except metadata.PackageNotFoundError:  # needed on another platform only (colorama on Windows)
            pins[key] = f"{requirement.name}{requirement.specifier}"
            continue
        pins[key] = f"{dist.metadata['Name']}=={dist.version}"
        todo.extend(dist.requires or [])
    return [pins[key] for key in sorted(pins)]


def _distribution(name: str) -> metadata.Distribution:
    try:
        return metadata.distribution(name)
    except metadata.PackageNotFoundError:
        raise ApolloBlenderError(f"the add-on needs {name!r}, which is not installed here; "
                                 f"pip install {name} and build again") from None


def _record_line(arcname: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{arcname},sha256={digest},{len(data)}"


def write_core_wheel(out_dir: Path, version: str) -> Path:
    """``apollo_blender_core-<version>-py3-none-any.whl`` of this package's files; returns its path."""
    dist_info = f"apollo_blender_core-{version}.dist-info"
    files = {f"apollo_blender_core/{path.relative_to(PACKAGE_DIR).as_posix()}": path.read_bytes()
             for path in sorted(PACKAGE_DIR.rglob("*"))
             if path.is_file() and "__pycache__" not in path.parts and not path.name.endswith(SKIP_SUFFIXES)}
    files[f"{dist_info}/METADATA"] = (f"Metadata-Version: 2.1\nName: apollo_blender_core\nVersion: {version}\n"
                                      "Summary: apollo_blender's pure core, for the Blender extension\n").encode()
    files[f"{dist_info}/WHEEL"] = (b"Wheel-Version: 1.0\nGenerator: apollo-blender addon build\n"
                                   b"Root-Is-Purelib: true\nTag: py3-none-any\n")
    record = [_record_line(name, data) for name, data in files.items()] + [f"{dist_info}/RECORD,,"]
    files[f"{dist_info}/RECORD"] = ("\n".join(record) + "\n").encode()
    target = out_dir / f"apollo_blender_core-{version}-py3-none-any.whl"
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as wheel:
        for name, data in files.items():
            wheel.writestr(name, data)
    return target


def _pip(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pip", *args, "--disable-pip-version-check", "--retries", "1",
                           "--timeout", "20"], capture_output=True, text=True, stdin=subprocess.DEVNULL)


def _pip_failure(run: subprocess.CompletedProcess[str]) -> str:
    lines = [line.strip() for line in (run.stderr or run.stdout).splitlines() if line.strip()]
    return lines[-1] if lines else f"pip exited with {run.returncode}"


def _unavailable(requirement: str, platform_name: str, why: str) -> ApolloBlenderError:
    return ApolloBlenderError(
        f"no wheel of {requirement} for Blender's Python {BLENDER_PYTHON} on {platform_name} could be had ({why}); "
        "check the network connection to the package index, or pass --wheel-dir with a folder holding that wheel")


def fetch_wheels(requirements: Sequence[str], platform_name: str, out_dir: Path, *,
                 wheel_dir: Path | None = None) -> list[Path]:
    """Download ``requirements`` as wheels for Blender's Python on ``platform_name`` into ``out_dir``.

    Args:
        requirements: ``name==version`` items (see :func:`runtime_requirements`).
        platform_name: a key of :data:`PLATFORM_TAGS`.
        out_dir: an empty folder; the wheels land there.
        wheel_dir: look only in this folder (offline builds) instead of the package index.

    Returns:
        The wheel paths, sorted.

    Raises:
        ApolloBlenderError: a requirement has no wheel for the platform (or none could be downloaded); the
            message names the requirement and the platform.
    """
    source = ["--no-index", "--find-links", str(wheel_dir)] if wheel_dir is not None else []
    platforms = [arg for tag in PLATFORM_TAGS[platform_name] for arg in ("--platform", tag)]
    pending = list(requirements)
    while pending:
        run = _pip(["download", "--only-binary=:all:", "--no-deps", "--python-version", BLENDER_PYTHON,
                    "--implementation", "cp", *platforms, "--dest", str(out_dir), *source, *pending])
        if run.returncode == 0:
            break
        missing = re.search(r"(?:No matching distribution found for|satisfies the requirement) (\S+)", run.stderr)
        if missing is None or missing.group(1) not in pending:
            raise ApolloBlenderError(f"pip could not download the add-on's wheels for {platform_name}: "
                                     f"{_pip_failure(run)}")
        requirement = missing.group(1)
        _build_pure_wheel(requirement, platform_name, out_dir, source)
        pending.remove(requirement)
    return sorted(out_dir.glob("*.whl"))


def _build_pure_wheel(requirement: str, platform_name: str, out_dir: Path, source: list[str]) -> None:
    """Build ``requirement`` from its source release into ``out_dir``, if it is pure Python (fits any platform)."""
    with tempfile.TemporaryDirectory(prefix="apollo-wheel-") as temp:
        run = _pip(["wheel", "--no-deps", "--wheel-dir", temp, *source, requirement])
        if run.returncode != 0:
            raise _unavailable(requirement, platform_name, f"pip found none and could not build one: "
                                                           f"{_pip_failure(run)}")
        (built,) = Path(temp).glob("*.whl")
        if not built.name.endswith("-none-any.whl"):
            raise _unavailable(requirement, platform_name, f"only its source is published, which builds a wheel "
                                                           f"for this machine only ({built.name})")
        built.replace(out_dir / built.name)


def extension_manifest(version: str, platform_name: str, wheels: Sequence[str]) -> str:
    """The add-on's manifest for one platform: its version, ``platforms`` and the ``wheels`` (zip paths)."""
    text = (ADDON_DIR / "blender_manifest.toml").read_text(encoding="utf-8")
    text = re.sub(r'(?m)^version = ".*"$', f'version = "{version}"', text)
    generated = f'platforms = ["{platform_name}"]\nwheels = [\n' + "".join(f'  "{w}",\n' for w in wheels) + "]\n"
    head, table, rest = text.partition("\n[")  # top-level keys go before the first table
    return f"{head.rstrip()}\n{generated}\n{table.lstrip()}{rest}" if table else f"{text.rstrip()}\n{generated}"


def extension_zip_name(version: str, platform_name: str) -> str:
    """The zip's name as Blender's ``build --split-platforms`` spells it: ``apollo_blender-0.1.0-linux_x64.zip``."""
    return f"apollo_blender-{version}-{platform_name.replace('-', '_')}.zip"


def build_extension_zips(out_dir: Path, platforms: Sequence[str], *, version: str | None = None,
                         wheel_dir: Path | None = None) -> list[Path]:
    """Write one extension zip per platform into ``out_dir``; returns their paths.

    Raises:
        ApolloBlenderError: an unknown platform, or a wheel that cannot be had (see :func:`fetch_wheels`).
    """
    unknown = [name for name in platforms if name not in PLATFORM_TAGS]
    if unknown or not platforms:
        raise ApolloBlenderError(f"cannot build the add-on for {unknown or 'no platform'}: choose from "
                                 f"{', '.join(PLATFORM_TAGS)} or all")
    version = version or _distribution(CORE_DISTRIBUTION).version
    out_dir = Path(out_dir).expanduser()
    out_dir.mkdir(parents=True, exist_ok=True)
    targets = []
    for platform_name in platforms:
        with tempfile.TemporaryDirectory(prefix="apollo-addon-") as temp:
            deps = Path(temp) / "deps"
            deps.mkdir()
            wheels = [write_core_wheel(Path(temp), version),
                      *fetch_wheels(runtime_requirements(platform_name), platform_name, deps, wheel_dir=wheel_dir)]
            target = out_dir / extension_zip_name(version, platform_name)
            with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as archive:
                names = [f"./wheels/{wheel.name}" for wheel in wheels]
                archive.writestr("blender_manifest.toml", extension_manifest(version, platform_name, names))
                archive.write(ADDON_DIR / "__init__.py", "__init__.py")
                for wheel in wheels:  # wheels are zips already
                    archive.write(wheel, f"wheels/{wheel.name}", compress_type=zipfile.ZIP_STORED)
            targets.append(target)
    return targets


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``addon`` (with ``build``) to ``subparsers``."""
    addon = subparsers.add_parser("addon", help="the Blender add-on (extension) of apollo_blender",
                                  description="Build the Blender 4.2+ extension (File > Import > ROS session / "
                                              "rosbag, URDF robot).")
    actions = addon.add_subparsers(dest="addon_command", metavar="ACTION")
    build = actions.add_parser(
        "build", help="write the extension zips, one per platform",
        description="Write apollo_blender-<version>-<platform>.zip (e.g. apollo_blender-0.1.0-linux_x64.zip), "
                    "installable with Blender's Preferences > Get Extensions > Install from Disk. The wheels "
                    "it bundles are downloaded for Blender's Python 3.11 with pip.")
    OUTPUT.add(build, what="the zips into this folder", note="default: .", metavar="DIR", default=".")
    build.add_argument("--platform", choices=["all", *PLATFORM_TAGS], default=None,
                       help="the platform to build for, or all (default: this machine's)")
    build.add_argument("--wheel-dir", metavar="DIR", type=Path, default=None,
                       help="take the wheels from this folder only, not the package index (offline builds)")
    build.set_defaults(func=run_addon_build)
    addon.set_defaults(func=lambda args: (addon.print_help(), 2)[1])


def run_addon_build(args: argparse.Namespace) -> int:
    """The ``addon build`` command: writes the extension zips, prints their paths."""
    choice = args.platform or blender_platform()
    platforms = list(PLATFORM_TAGS) if choice == "all" else [choice]
    for path in build_extension_zips(Path(args.output), platforms, wheel_dir=args.wheel_dir):
        print(f"wrote {path}")
    return 0
