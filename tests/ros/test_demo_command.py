"""`apollo-blender demo` refuses bad input with a clear message before it starts anything."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from apollo_blender_core.cli import main
from apollo_blender_core.errors import URDFError
from apollo_blender_ros.demo import demo_robot


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--duration", "0"], "error: --duration 0.0 is out of range: record between 1 and 600 seconds"),
        (["--duration", "601"], "error: --duration 601.0 is out of range"),
        (["--fps", "0"], "error: --fps 0 is out of range: use 1..120"),
        (["--samples", "0"], "error: --samples must be a whole number of at least 1, got '0'"),
        (["--samples", "5000"], "error: --samples 5000 is out of range: use 1..4096"),
    ],
)
def test_out_of_range_options_fail_before_any_work(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demo", "-o", str(tmp_path), *argv]) == 1
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(("resolution", "message"), [
    ("960", "error: the resolution must be WIDTHxHEIGHT, e.g. 1280x720; got '960'"),
    ("axb", "error: the resolution must be WIDTHxHEIGHT"),
    ("8x8", "error: --resolution 8x8 is out of range: use 16..8192 pixels per side"),
    ("100000x10", "error: --resolution 100000x10 is out of range"),
])
def test_bad_resolution_is_one_error_line(resolution: str, message: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "-o", str(tmp_path), "--resolution", resolution]) == 1  # read as render reads it
    err = capsys.readouterr().err
    assert err.startswith(message) and "Traceback" not in err


def test_missing_demo_robot_package_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "airo_models", None)  # what find_spec reports for an absent package
    with pytest.raises(URDFError, match=r"pip install airo-models==0\.0\.12"):
        demo_robot.find_demo_urdf()


def test_missing_bpy_or_rclpy_is_named_with_the_fix(monkeypatch: pytest.MonkeyPatch) -> None:
    from apollo_blender_ros.demo.command import DemoError, check_demo_requirements

    monkeypatch.setitem(sys.modules, "bpy", None)
    monkeypatch.setitem(sys.modules, "rclpy", None)
    with pytest.raises(DemoError, match=r"lacks: rclpy \(ROS 2's rclpy.*bpy \(Blender as a Python module"):
        check_demo_requirements()


def test_the_suggested_next_commands_exist(tmp_path: Path) -> None:
    import shlex

    from apollo_blender_core.cli import build_parser
    from apollo_blender_ros.demo.command import DemoPaths, _next_commands

    suggested = [c for c in _next_commands(DemoPaths(tmp_path)) if c.startswith("apollo-blender ")]
    assert len(suggested) >= 3
    for command in suggested:
        args = build_parser().parse_args(shlex.split(command)[1:])  # exits (fails the test) if it does not parse
        assert callable(args.func)
