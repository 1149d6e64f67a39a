"""Meshes that are not found are never silent: `info`, `replay`, `convert` and `urdd build` print the same line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import trimesh
from conftest import shared_data
from support.ros_messages import S, joint_state

from apollo_blender_core.cli import main
from apollo_blender_core.session import SessionWriter

TINY_URI = "package://tiny_description/meshes/box.stl"
TINY_URDF = f"""<robot name="tiny">
  <link name="base_link"><visual><geometry><mesh filename="{TINY_URI}"/></geometry></visual></link>
  <link name="upper"><visual><geometry><box size="0.05 0.05 0.5"/></geometry></visual></link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="flange" type="fixed"><parent link="upper"/><child link="tool"/></joint>
</robot>"""
TINY_LINE = f"warning: robot 'tiny': 1 of 1 meshes not found (first: {TINY_URI}); pass --package-path PKG=DIR"
PR2_LINE = ("warning: robot 'pr2': 37 of 37 meshes not found (first: package://pr2_description/meshes/base_v0/"
            "base.dae); pass --package-path PKG=DIR")
PR2_BAGS = ("pr2_joint_states_sqlite3", "pr2_joint_states_mcap")


@pytest.fixture(autouse=True)
def _no_ros_packages(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Meshes come only from the package paths each test gives; the URDD cache is the test's own."""
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))


def _lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line.strip() for line in capsys.readouterr().out.splitlines()]


def _tiny(tmp_path: Path) -> tuple[Path, str]:
    """The tiny URDF and the ``--package-path`` entry that finds its mesh."""
    mesh = tmp_path / "src" / "tiny_description" / "meshes" / "box.stl"
    mesh.parent.mkdir(parents=True)
    trimesh.creation.box(extents=(0.2, 0.2, 0.1)).export(mesh)
    urdf = tmp_path / "robot" / "tiny.urdf"
    urdf.parent.mkdir()
    urdf.write_text(TINY_URDF)
    return urdf, f"tiny_description={mesh.parents[1]}"


def _pr2_package() -> str:
    return f"pr2_description={shared_data('urdf', 'pr2', 'moveit_resources_pr2_description', 'urdf')}"


@pytest.mark.parametrize("bag", PR2_BAGS)
def test_info_reports_the_missing_meshes_of_every_bag_format(bag: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = shared_data("bags", "derived", bag)
    assert main(["info", str(path)]) == 0
    lines = _lines(capsys)
    assert [line for line in lines if "meshes not found" in line] == [PR2_LINE]
    assert main(["info", str(path), "--package-path", _pr2_package()]) == 0
    assert not any("meshes not found" in line for line in _lines(capsys))
    assert main(["info", str(path), "--json"]) == 0
    (meshes,) = json.loads(capsys.readouterr().out)["meshes"]
    assert meshes["robot"] == "pr2" and meshes["total"] == 37 and len(meshes["missing"]) == 37


def test_convert_and_info_on_the_converted_session_agree(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = shared_data("bags", "derived", "pr2_joint_states_sqlite3")
    session = tmp_path / "pr2.mcap"
    assert main(["convert", str(bag), "-o", str(session), "--quiet"]) == 0
    assert [line for line in _lines(capsys) if "meshes not found" in line] == [PR2_LINE]
    assert main(["info", str(session)]) == 0
    assert [line for line in _lines(capsys) if "meshes not found" in line] == [PR2_LINE]
    embedded = tmp_path / "pr2_meshes.mcap"
    assert main(["convert", str(bag), "-o", str(embedded), "--quiet", "--package-path", _pr2_package()]) == 0
    assert not any("meshes not found" in line for line in _lines(capsys))
    assert main(["info", str(embedded)]) == 0  # the meshes travel with the session now: no package path needed
    assert not any("meshes not found" in line for line in _lines(capsys))


def test_urdd_build_counts_the_links_with_geometry(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf, package = _tiny(tmp_path)
    build = ["urdd", "build", str(urdf), "-o", str(tmp_path / "robots"), "--no-decomposition", "--quiet"]
    assert main(build) == 0
    lines = _lines(capsys)
    assert [line for line in lines if "meshes not found" in line] == [TINY_LINE]
    assert lines[-1] == "built tiny: 1 of 3 links have geometry (1 lost to missing meshes, 1 have no visual)"
    assert main([*build, "--package-path", package]) == 0
    lines = _lines(capsys)
    assert not any("meshes not found" in line for line in lines)
    assert lines[-1] == "built tiny: 2 of 3 links have geometry (1 have no visual)"
    assert main([*build, "--package-path", package]) == 0
    assert _lines(capsys)[-1] == "reused tiny: 2 of 3 links have geometry (1 have no visual)"


def _joint_states_only(path: Path) -> Path:
    with SessionWriter(path) as writer:
        topic = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(11):
            writer.write(topic, joint_state(k * S // 10, ["shoulder"], [k / 10]), k * S // 10)
    return path


def test_replay_with_urdf_reports_its_missing_meshes(tmp_path: Path, capsys: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    urdf, package = _tiny(tmp_path)
    session = _joint_states_only(tmp_path / "run.mcap")
    replay = ["replay", str(session), "--urdf", str(urdf), "--quiet"]
    assert main([*replay, "-o", str(tmp_path / "a.blend")]) == 0
    assert [line for line in _lines(capsys) if "meshes not found" in line] == [TINY_LINE]
    assert main([*replay, "-o", str(tmp_path / "b.blend"), "--package-path", package]) == 0
    lines = _lines(capsys)
    assert not any("meshes not found" in line for line in lines)
    built = [line for line in lines if line.startswith("robot 'tiny'")]
    assert len(built) == 1 and ", URDD " in built[0]
