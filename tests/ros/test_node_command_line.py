"""The command line of the package's nodes (the recorder and the demo publisher), run as real processes:
``--help``, misspelled parameters and arguments given without ``--ros-args``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")

from apollo_blender_ros.demo.publisher import PARAMETERS as DEMO_PARAMETERS
from apollo_blender_ros.parameters import PARAMETERS as RECORDER_PARAMETERS

# console script -> (its parameters, a misspelled parameter, the name the error must suggest)
NODES = {
    "apollo-blender-record": (RECORDER_PARAMETERS, "max_duraton_s:=3.0", "max_duration_s"),
    "demo_publisher": (DEMO_PARAMETERS, "duraton_s:=3.0", "duration_s"),
}


def console_script(name: str) -> Path:
    path = Path(sys.executable).with_name(name)
    if not path.exists():
        pytest.skip(f"console script {name} is not installed next to {sys.executable}")
    return path


def run_in(cwd: Path, env: dict[str, str], *command: str | Path) -> subprocess.CompletedProcess[str]:
    """Run ``command`` in the empty folder ``cwd`` with a ROS_HOME that does not exist yet: rclpy.init would
    create its log file there."""
    home = cwd.parent / "ros_home"
    env = {**env, "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")}
    return subprocess.run([str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True, timeout=60)


@pytest.fixture
def empty_cwd(tmp_path: Path) -> Path:
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    return cwd


@pytest.mark.parametrize("script", sorted(NODES))
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_lists_the_parameters_and_starts_nothing(
    script: str, flag: str, empty_cwd: Path, ros_env: dict[str, str]
) -> None:
    parameters = NODES[script][0]
    result = run_in(empty_cwd, ros_env, console_script(script), flag)
    assert result.returncode == 0, result.stderr
    usage = result.stdout
    assert usage.startswith(f"usage: {script} ") and "--ros-args -p NAME:=VALUE" in usage
    rows = {line.split()[0]: line for line in usage.splitlines() if line.startswith("  ")}
    assert set(rows) == set(parameters)
    for name, (default, text) in parameters.items():
        assert text in rows[name]
        shown = ("true" if default else "false") if isinstance(default, bool) else str(default) or "''"
        assert rows[name].split()[1] == shown.split()[0], (name, rows[name])
    assert list(empty_cwd.iterdir()) == [], "--help wrote into the current folder"
    assert not (empty_cwd.parent / "ros_home").exists(), "--help initialised rclpy (it wrote a ROS log)"


@pytest.mark.parametrize("script", sorted(NODES))
def test_a_misspelled_parameter_is_an_error_naming_the_right_one(
    script: str, empty_cwd: Path, ros_env: dict[str, str]
) -> None:
    _, typo, suggestion = NODES[script]
    result = run_in(empty_cwd, ros_env, console_script(script), "--ros-args", "-p", typo)
    assert result.returncode != 0
    wrong = typo.partition(":=")[0]
    assert f"error: unknown parameter '{wrong}' (did you mean '{suggestion}'?)" in result.stderr
    assert "Traceback" not in result.stderr
    assert "recording to" not in result.stderr and "publishing" not in result.stderr
    assert list(empty_cwd.iterdir()) == [], "nothing is recorded"


def test_valid_parameters_and_ros_own_ones_are_accepted(empty_cwd: Path, ros_env: dict[str, str]) -> None:
    """``use_sim_time`` is declared by rclpy itself; a wrong value of a known parameter is still its own error."""
    result = run_in(empty_cwd, ros_env, console_script("apollo-blender-record"), "--ros-args",
                    "-p", "use_sim_time:=false", "-p", "max_duration_s:=2", "-p", "flush_period_s:=0")
    assert result.returncode == 2
    assert "error: parameter flush_period_s must be > 0" in result.stderr and "unknown" not in result.stderr


@pytest.mark.parametrize("script", sorted(NODES))
def test_parameters_without_ros_args_are_refused(script: str, empty_cwd: Path, ros_env: dict[str, str]) -> None:
    """ROS ignores arguments outside --ros-args: ``-p x:=1`` alone would silently do nothing."""
    _, typo, _ = NODES[script]
    result = run_in(empty_cwd, ros_env, console_script(script), "-p", typo)
    assert result.returncode != 0
    assert "error: unexpected argument '-p': parameters go after --ros-args" in result.stderr
    assert list(empty_cwd.iterdir()) == [] and not (empty_cwd.parent / "ros_home").exists()
