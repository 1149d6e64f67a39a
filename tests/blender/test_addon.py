"""The Blender extension: registered headless, its import operators called; the built zip passes Blender's own
validation, installs with Blender's tool and works from the wheels it bundles."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from conftest import shared_data  # noqa: E402
from support.ros_messages import S, cdr, joint_state, marker, marker_array, tf_message  # noqa: E402
from support.ros_messages import T as MSG  # noqa: E402

from apollo_blender_core.errors import ApolloBlenderError  # noqa: E402

FANUC = ("urdf", "fanuc", "moveit_resources_fanuc_description", "urdf", "fanuc.urdf")
CUBE_BAG = ("bags", "ros1", "markers", "only-a-cube.bag")


@pytest.fixture
def addon(monkeypatch: Any, tmp_path: Path) -> Any:
    from apollo_blender_core import addon as module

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


def test_import_ros_session_reads_the_style_file(addon: Any, tmp_path: Path) -> None:
    bag = shared_data(*CUBE_BAG)
    style = tmp_path / "style.yaml"
    style.write_text("/scan: {colour: red}\n", encoding="utf-8")
    with pytest.raises(RuntimeError, match=r"style file .*style.yaml: /scan: unknown key 'colour'"):
        bpy.ops.import_scene.apollo_ros_session(filepath=str(bag), look="none", style=str(style))
    style.write_text("/scan: {color: '#ff8800', decay: all}\n", encoding="utf-8")
    assert bpy.ops.import_scene.apollo_ros_session(filepath=str(bag), look="none", style=str(style)) == {"FINISHED"}


def test_bad_input_is_reported_not_raised_as_a_traceback(addon: Any, tmp_path: Path) -> None:
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    with pytest.raises(RuntimeError, match="Error"):
        bpy.ops.import_scene.apollo_ros_session(filepath=str(broken))
    with pytest.raises(RuntimeError, match="package path"):
        bpy.ops.import_scene.apollo_urdf(filepath=str(tmp_path / "x.urdf"), package_paths="no-equals-sign")


BLENDER_EXT = Path(bpy.utils.system_resource("SCRIPTS"), "addons_core", "bl_pkg", "cli", "blender_ext.py")

ARM_URDF = """<robot name="tiny">
  <link name="base_link"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="upper"><visual><origin xyz="0 0 0.25"/><geometry><box size="0.05 0.05 0.5"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""

# Blender's own steps after Install from Disk: sync the extension's wheels, enable it (which calls its register()).
# Then the site-packages of this environment are taken off the path (numpy stays: Blender ships it), so the
# import below can only use what the extension brought.
INSTALLED_CHECK = r"""
import os, site, sys
import bpy, addon_utils, numpy
module = "bl_ext.user_default.apollo_blender"
addon_utils.extensions_refresh(addon_modules_pending=[module])
def fail(exc):
    raise exc
addon_utils.enable(module, default_set=True, handle_error=fail)
venv = set(site.getsitepackages())
sys.path[:] = [p for p in sys.path if p not in venv]
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in getattr(f, "__module__", "")]
print(bpy.ops.import_scene.apollo_ros_session(filepath=sys.argv[1], look="none"))
import apollo_blender_core, lxml, mcap
print("from", apollo_blender_core.__file__, lxml.__file__, mcap.__file__)
print("objects", sorted(o.name for o in bpy.data.objects), flush=True)
# bpy 4.5 can hang in its C-level teardown when stdio is not a terminal; the work is printed by now
os._exit(0)
"""


def _blender_ext(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(BLENDER_EXT), *args], capture_output=True, text=True, timeout=300,
                          stdin=subprocess.DEVNULL)


def _write_session(path: Path) -> Path:
    """A session with a latched description, 1 s of joint states at 50 Hz, /tf and one marker."""
    from apollo_blender_core.session import SessionWriter

    t0 = 1_700_000_000 * S
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, cdr(MSG["std_msgs/msg/String"](data=ARM_URDF), "std_msgs/msg/String"), t0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        mk = writer.add_topic("/markers", "visualization_msgs/msg/MarkerArray")
        for k in range(51):
            t = t0 + k * S // 50
            writer.write(js, joint_state(t, ["shoulder"], [k / 50]), t)
            writer.write(tf, tf_message(t, "odom", "base_link", (k / 100, 0, 0)), t)
        writer.write(mk, marker_array([marker(t0, "odom")]), t0)
    return path


def test_addon_build_writes_an_extension_that_blender_validates_installs_and_runs(tmp_path: Path) -> None:
    from apollo_blender_core.cli import main
    from apollo_blender_core.cli.addon_build import extension_zip_name

    assert main(["addon", "build", "--platform", "linux-x64", "-o", str(tmp_path / "dist")]) == 0
    (zip_path,) = (tmp_path / "dist").glob("*.zip")
    assert zip_path.name == extension_zip_name("0.1.0", "linux-x64") == "apollo_blender-0.1.0-linux_x64.zip"
    validated = _blender_ext("validate", str(zip_path))
    assert validated.returncode == 0, validated.stdout + validated.stderr

    archive = zipfile.ZipFile(zip_path)
    wheels = sorted(n.removeprefix("wheels/") for n in archive.namelist() if n.startswith("wheels/"))
    manifest = archive.read("blender_manifest.toml").decode()
    assert 'platforms = ["linux-x64"]' in manifest
    assert all(f'"./wheels/{w}"' in manifest for w in wheels) and manifest.count(".whl") == len(wheels)
    names = {w.split("-")[0].lower() for w in wheels}
    assert {"apollo_blender_core", "rosbags", "mcap", "lxml", "trimesh", "urdf_parser_py", "xacro"} <= names
    assert not names & {"numpy", "scipy", "bpy", "rclpy"}  # Blender ships numpy; the rest is not needed
    assert all(w.endswith(("-none-any.whl", "x86_64.whl")) for w in wheels)
    assert not any(n.startswith("vendor/") for n in archive.namelist())

    user = tmp_path / "blender_user"
    repo = user / "extensions" / "user_default"
    repo.mkdir(parents=True)
    installed = _blender_ext("install-files", "--local-dir", str(repo), "--python-version", "3.11.0", str(zip_path))
    assert installed.returncode == 0, installed.stdout + installed.stderr
    assert (repo / "apollo_blender" / "blender_manifest.toml").is_file()

    session = _write_session(tmp_path / "arm.mcap")
    # without PYTHONPATH, which could name a source checkout: Blender must find only what the extension brought
    env = {**{k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, "BLENDER_USER_RESOURCES": str(user),
           "APOLLO_BLENDER_CACHE": str(tmp_path / "cache")}
    run = subprocess.run([sys.executable, "-c", INSTALLED_CHECK, str(session)], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path, env=env, stdin=subprocess.DEVNULL)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "{'FINISHED'}" in run.stdout, run.stdout + run.stderr
    sources = next(line for line in run.stdout.splitlines() if line.startswith("from ")).split()[1:]
    assert all(str(user / "extensions" / ".local") in path for path in sources), sources  # the bundled wheels
    objects = next(line for line in run.stdout.splitlines() if line.startswith("objects "))
    assert "upper" in objects and "base_link" in objects


def test_an_unavailable_wheel_is_an_error_naming_package_and_platform(tmp_path: Path, capsys: Any) -> None:
    from apollo_blender_core.cli import main
    from apollo_blender_core.cli.addon_build import build_extension_zips

    empty = tmp_path / "no_wheels"
    empty.mkdir()
    with pytest.raises(ApolloBlenderError, match=r"no wheel of \S+==\S+ for Blender's Python 3.11 on macos-arm64"):
        build_extension_zips(tmp_path, ["macos-arm64"], wheel_dir=empty)
    assert main(["addon", "build", "--platform", "windows-x64", "--wheel-dir", str(empty), "-o", str(tmp_path)]) == 1
    assert "error: no wheel of" in capsys.readouterr().err
    with pytest.raises(ApolloBlenderError, match="choose from linux-x64, macos-arm64, windows-x64"):
        build_extension_zips(tmp_path, ["amiga-m68k"])
    assert not list(tmp_path.glob("*.zip"))
