"""`apollo-blender robot info` and `apollo-blender robot fk`, through the real dispatcher."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from apollo_blender_core.cli import main
from apollo_blender_core.urdd.robots import load_robot


def ur5_path() -> Path:
    return shared_data("urdf", "ur5", "ur_description", "urdf", "ur5.urdf")


def test_info_prints_the_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robot", "info", str(ur5_path())]) == 0
    out = capsys.readouterr().out
    assert "robot ur5_robot" in out
    assert "links: 11 (root: base_link)" in out
    assert "joints: 10 (4 fixed, 6 revolute)" in out
    assert "degrees of freedom: 6" in out
    assert "elbow_joint          [-3.14159, 3.14159]" in out
    assert "missing meshes: 0" in out
    assert "<transmission>" in out


def test_info_json_lists_mimics_and_missing_meshes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "g.urdf"
    path.write_text("""<robot name="g"><link name="a"><visual><geometry><mesh filename="package://nope/x.stl"/>
      </geometry></visual></link><link name="b"/><link name="c"/>
      <joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint>
      <joint name="k" type="continuous"><parent link="a"/><child link="c"/><mimic joint="j" multiplier="-1"/></joint>
      </robot>""")
    assert main(["robot", "info", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["joints_by_type"] == {"continuous": 2}
    assert summary["mimic_joints"] == {"k": {"joint": "j", "multiplier": -1.0, "offset": 0.0}}
    assert summary["dofs"] == [{"name": "j", "lower": -float("inf"), "upper": float("inf")}]
    assert summary["missing_meshes"] == ["package://nope/x.stl"]
    assert main(["robot", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "k = -1 * j + 0" in out and "j  [unlimited, unlimited]" in out and "package://nope/x.stl" in out
    assert summary["joints"][1] == {"name": "k", "type": "continuous", "parent": "a", "child": "c"}
    assert main(["robot", "info", str(path), "--tree"]) == 0
    out = capsys.readouterr().out
    assert "tree:\n  a\n    b  <- j (continuous)\n    c  <- k (continuous)\n" in out


def test_package_path_option_resolves_meshes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pkg = tmp_path / "somewhere" / "meshes_pkg"
    pkg.mkdir(parents=True)
    (pkg / "x.stl").write_text("solid\nendsolid\n")
    path = tmp_path / "r.urdf"
    path.write_text('<robot name="r"><link name="a"><visual><geometry><mesh filename="package://mp/x.stl"/>'
                    "</geometry></visual></link></robot>")
    assert main(["robot", "info", str(path), "--json", "--package-path", f"mp={pkg}"]) == 0
    assert json.loads(capsys.readouterr().out)["missing_meshes"] == []


def test_fk_prints_poses_that_match_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    q = [0.1, -0.5, 0.7, 0.2, -0.3, 0.4]
    assert main(["robot", "fk", str(ur5_path()), "--q", *map(str, q), "--link", "tool0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    robot = load_robot(ur5_path())
    expected = robot.fk(q)[robot.link_index("tool0")]
    (pose,) = result["poses"]
    np.testing.assert_allclose(pose["xyz"], expected[:3, 3], atol=1e-12)
    assert main(["robot", "fk", str(ur5_path()), "--q", *map(str, q), "--link", "tool0"]) == 0
    header, row = capsys.readouterr().out.splitlines()[1:]
    assert header.split() == ["link", "x", "y", "z", "qx", "qy", "qz", "qw", "roll", "pitch", "yaw"]
    assert row.split()[0] == "tool0"
    text_values = [float(v) for v in row.split()[1:]]
    np.testing.assert_allclose(text_values, [*pose["xyz"], *pose["quaternion_xyzw"], *pose["rpy"]], atol=1e-6)
    assert main(["robot", "fk", str(ur5_path()), "--q", "elbow_joint=0.7"]) == 0
    out = capsys.readouterr().out
    assert "q = [0, 0, 0.7, 0, 0, 0]" in out
    assert len([line for line in out.splitlines() if line.startswith(("base", "shoulder", "tool0"))]) >= 4


def test_fk_puts_unnamed_dofs_at_0_or_their_nearest_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "lifts.urdf"
    path.write_text("""<robot name="lifts"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="low" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="0.2" upper="0.5" effort="1" velocity="1"/></joint>
      <joint name="free" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>""")
    assert main(["robot", "fk", str(path), "--q", "free=0.3", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["q"] == {"low": 0.2, "free": 0.3}
    assert main(["robot", "fk", str(path), "--q", "low=0.4", "--link", "c", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["q"] == {"low": 0.4, "free": 0.0}
    np.testing.assert_allclose(result["poses"][0]["xyz"], [0, 0, 0.4], atol=1e-12)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--q", "1", "2"], "--q got 2 values but robot 'ur5_robot' has 6 DoFs"),
        (["--q", "nope=1"], "no degree of freedom 'nope'"),
        (["--q", "elbow_joint=abc"], "'elbow_joint=abc' is not a number"),
        (["--link", "hand"], "no link 'hand'"),
        (["--package-path", "broken"], "not of the form PKG=DIR"),
    ],
)
def test_fk_bad_input_is_an_error_line(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robot", "fk", str(ur5_path()), *argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err
    assert "Traceback" not in err


def test_info_on_a_bad_file_is_an_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='r'><link name='a'/><joint name='j' type='hinge'/></robot>")
    assert main(["robot", "info", str(path)]) == 1
    assert "unknown type 'hinge'" in capsys.readouterr().err
    assert main(["robot", "info", str(tmp_path / "missing.urdf")]) == 1
    assert "does not exist" in capsys.readouterr().err


def test_help_works_in_a_subprocess() -> None:
    for argv in (["robot", "--help"], ["robot", "info", "--help"], ["robot", "fk", "--help"]):
        done = subprocess.run([sys.executable, "-m", "apollo_blender_core.cli", *argv], capture_output=True,
                              text=True, timeout=60, check=False)
        assert done.returncode == 0, done.stderr
        assert "usage: apollo-blender robot" in done.stdout


def test_xacro_arg_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "one.xacro"
    path.write_text('<robot name="one" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:arg name="n" default="a"/>'
                    '<link name="$(arg n)"/></robot>')
    assert main(["robot", "info", str(path), "--json", "--xacro-arg", "n:=base"]) == 0
    assert json.loads(capsys.readouterr().out)["links"] == ["base"]
    assert main(["robot", "info", str(path), "--xacro-arg", "oops"]) == 1
    assert "NAME:=VALUE" in capsys.readouterr().err
