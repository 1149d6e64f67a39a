"""The Blender extension: registered headless, its import operators called; the built zip works on its own."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from conftest import shared_data  # noqa: E402

FANUC = ("urdf", "fanuc", "moveit_resources_fanuc_description", "urdf", "fanuc.urdf")
CUBE_BAG = ("bags", "ros1", "markers", "only-a-cube.bag")


@pytest.fixture
def addon(monkeypatch: Any, tmp_path: Path) -> Any:
    from apollo_blender_core.blender import addon as module

    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    module.register()
    yield module
    module.unregister()


def test_operators_are_registered_in_the_import_menu(addon: Any) -> None:
    assert hasattr(bpy.ops.import_scene, "apollo_ros_session")
    assert hasattr(bpy.ops.import_scene, "apollo_urdf")
    assert addon._menu in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()


def test_import_urdf_spawns_the_robot(addon: Any) -> None:
    urdf = shared_data(*FANUC)
    assert bpy.ops.import_scene.apollo_urdf(filepath=str(urdf)) == {"FINISHED"}
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    assert len(meshes) >= 6  # six links with STL visuals


def test_import_ros_session_replays_markers_with_options(addon: Any) -> None:
    bag = shared_data(*CUBE_BAG)
    result = bpy.ops.import_scene.apollo_ros_session(filepath=str(bag), fps=24.0, look="none")
    assert result == {"FINISHED"}
    scene = bpy.context.scene
    assert scene.render.fps == 24
    assert bpy.data.collections.get("markers//0") is not None
    assert scene.camera is not None


def test_bad_input_is_reported_not_raised_as_a_traceback(addon: Any, tmp_path: Path) -> None:
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    with pytest.raises(RuntimeError, match="Error"):
        bpy.ops.import_scene.apollo_ros_session(filepath=str(broken))
    with pytest.raises(RuntimeError, match="package path"):
        bpy.ops.import_scene.apollo_urdf(filepath=str(tmp_path / "x.urdf"), package_paths="no-equals-sign")


ZIP_CHECK = r"""
import sys, zipfile, pathlib, importlib
zip_path, out, bag = sys.argv[1], pathlib.Path(sys.argv[2]), sys.argv[3]
zipfile.ZipFile(zip_path).extractall(out / "apollo_blender_ext")
sys.path.insert(0, str(out))
import bpy
ext = importlib.import_module("apollo_blender_ext")
ext.register()
import apollo_blender_core
assert str(out) in apollo_blender_core.__file__, apollo_blender_core.__file__  # the vendored copy is used
print(bpy.ops.import_scene.apollo_ros_session(filepath=bag, look="none"))
print(sorted(c.name for c in bpy.data.collections if c.name.startswith("markers/")), flush=True)
# bpy 4.5 can hang in its C-level teardown (after Python has finalised) when stdio is not a terminal; the add-on's
# work is done and printed by now, so leave without that teardown
import os
os._exit(0)
"""


def test_addon_build_writes_a_self_contained_extension_zip(tmp_path: Path, monkeypatch: Any) -> None:
    from apollo_blender_core.cli import main

    bag = shared_data(*CUBE_BAG)
    assert main(["addon", "build", "-o", str(tmp_path)]) == 0
    (zip_path,) = tmp_path.glob("apollo_blender-*.zip")
    names = set(zipfile.ZipFile(zip_path).namelist())
    assert {"blender_manifest.toml", "__init__.py", "vendor/apollo_blender_core/replay.py",
            "vendor/rosbags/highlevel/__init__.py", "vendor/trimesh/__init__.py"} <= names
    assert not any(n.startswith("vendor/numpy/") for n in names)  # Blender ships numpy
    manifest = zipfile.ZipFile(zip_path).read("blender_manifest.toml").decode()
    assert 'blender_version_min = "4.2.0"' in manifest and "platforms = [" in manifest
    env_cache = tmp_path / "cache"
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(env_cache))
    run = subprocess.run([sys.executable, "-c", ZIP_CHECK, str(zip_path), str(tmp_path), str(bag)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path,
                         stdin=subprocess.DEVNULL)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "{'FINISHED'}" in run.stdout and "markers//0" in run.stdout
