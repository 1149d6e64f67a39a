"""launch/record.launch.py: its structure statically (launch/launch_ros are not on PyPI), the executable for real
with the same parameters through ``--ros-args``, and a real launch when launch_ros is importable."""

from __future__ import annotations

import ast
import importlib.util
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from apollo_blender_ros.parameters import PARAMETERS, config_from_parameters

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "launch" / "record.launch.py"
#: The recorder's main parameters; the launch file must offer each one.
MAIN_PARAMETERS = {"output", "robot_description_topic", "joint_states_topics", "marker_topics",
                   "marker_array_topics", "record_tf", "extra_topics", "package_paths", "max_duration_s",
                   "flush_period_s", "embed_meshes"}


def launch_tree() -> ast.Module:
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def launch_arguments() -> list[tuple[str, str, str]]:
    """The ARGUMENTS table of the launch file, evaluated from its literal."""
    for node in launch_tree().body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "ARGUMENTS" for t in node.targets):
            value = ast.literal_eval(node.value)
            assert isinstance(value, list)
            return [tuple(item) for item in value]  # type: ignore[misc]
    raise AssertionError("launch/record.launch.py has no ARGUMENTS table")


def calls(name: str) -> list[ast.Call]:
    return [n for n in ast.walk(launch_tree())
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == name]


def test_launch_arguments_are_the_nodes_parameters() -> None:
    names = [name for name, _, _ in launch_arguments()]
    assert len(names) == len(set(names))
    assert set(names) >= MAIN_PARAMETERS, MAIN_PARAMETERS - set(names)
    assert set(names) <= set(PARAMETERS), set(names) - set(PARAMETERS)
    assert all(isinstance(default, str) and text for _, default, text in launch_arguments())


def test_launch_file_starts_the_recorder_with_every_argument_as_a_parameter() -> None:
    (node,) = calls("Node")
    keywords = {kw.arg: kw.value for kw in node.keywords}
    assert ast.literal_eval(keywords["package"]) == "apollo_blender"
    assert ast.literal_eval(keywords["executable"]) == "recorder"
    params = keywords["parameters"]
    assert isinstance(params, ast.List) and len(params.elts) == 1
    comp = params.elts[0]
    assert isinstance(comp, ast.DictComp)  # {name: ParameterValue(LaunchConfiguration(name), value_type=str) ...}
    assert isinstance(comp.generators[0].iter, ast.Name) and comp.generators[0].iter.id == "ARGUMENTS"
    assert isinstance(comp.value, ast.Call) and getattr(comp.value.func, "id", None) == "ParameterValue"
    (declare,) = calls("DeclareLaunchArgument")
    assert any(isinstance(n, ast.comprehension) and getattr(n.iter, "id", None) == "ARGUMENTS"
               for n in ast.walk(launch_tree()))
    assert isinstance(declare.args[0], ast.Name)


def test_launch_defaults_mean_the_same_as_the_node_defaults() -> None:
    node_defaults = {name: default for name, (default, _) in PARAMETERS.items()}
    launch_values = dict(node_defaults)
    launch_values.update({name: default for name, default, _ in launch_arguments()})
    node_defaults["output"] = launch_values["output"] = "x.mcap"
    assert config_from_parameters(launch_values) == config_from_parameters(node_defaults)


def test_setup_installs_the_launch_file(tmp_path: Path) -> None:
    # setuptools' own install_data step, where `ros2 launch apollo_blender record.launch.py` looks for the file
    result = subprocess.run([sys.executable, "setup.py", "-q", "install_data", "--install-dir", str(tmp_path)],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    share = tmp_path / "share"
    assert (share / "apollo_blender" / "launch" / LAUNCH_FILE.name).read_bytes() == LAUNCH_FILE.read_bytes()
    assert (share / "ament_index" / "resource_index" / "packages" / "apollo_blender").is_file()


def yaml_string(value: str) -> str:
    """A launch argument's string as a --ros-args value that stays a string (launch passes value_type=str)."""
    return "'" + value.replace("'", "''") + "'"


def run_then_interrupt(command: list[str], env: dict[str, str], log: Path, cwd: Path | None = None) -> str:
    """Run the recorder until its first status line, then SIGINT it (nothing publishes here, and max_duration_s
    counts from the first message); returns what it printed."""
    with log.open("wb") as out:
        process = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT, cwd=cwd)
        try:
            deadline = time.monotonic() + 60.0
            while "| queue " not in log.read_text() and process.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            process.send_signal(signal.SIGINT)
            assert process.wait(30) == 0, log.read_text()[-3000:]
        finally:
            if process.poll() is None:
                process.kill()
                process.wait(10)
    return log.read_text()


def test_executable_runs_with_the_launch_files_parameters(tmp_path: Path, ros_env: dict[str, str]) -> None:
    pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
    script = shutil.which("apollo-blender-record", path=str(Path(sys.executable).parent))
    command = [script] if script else [sys.executable, "-m", "apollo_blender_ros.recorder"]
    values = {name: default for name, default, _ in launch_arguments()}
    values.update(output=str(tmp_path / "launched.mcap"), max_duration_s="1.5", status_period_s="0.5",
                  package_paths=f"ur_description={tmp_path},/opt/robots", extra_topics="/a,/b")
    args = ["--ros-args"]
    for name, value in values.items():
        args += ["-p", f"{name}:={yaml_string(value)}"]
    log = run_then_interrupt([*command, *args], ros_env, tmp_path / "recorder.log")
    assert "stopped by SIGINT" in log and "Traceback" not in log
    # the strings were understood as the node's types
    assert "record_tf=True" in log and "embed_meshes=True" in log and "max_duration_s=1.5" in log
    assert "joint_states_topics=['/joint_states']" in log and "marker_topics=['*']" in log
    assert "extra_topics=['/a', '/b']" in log
    assert f"package_paths=['ur_description={tmp_path}', '/opt/robots']" in log
    assert "never published: /robot_description, /joint_states, /a, /b" in log
    from mcap.reader import make_reader

    with (tmp_path / "launched.mcap").open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None, "the file is complete (has a summary)"


def test_real_launch_when_launch_ros_is_installed(tmp_path: Path, ros_env: dict[str, str]) -> None:
    if importlib.util.find_spec("launch_ros") is None or importlib.util.find_spec("ros2launch") is None:
        pytest.skip("launch_ros/ros2launch are not installed (not on PyPI); the static tests above cover the file")
    out = tmp_path / "via_launch.mcap"
    env = dict(ros_env)
    run_then_interrupt(["ros2", "launch", str(LAUNCH_FILE), f"output:={out}", "status_period_s:=0.5"], env,
                       tmp_path / "launch.log", cwd=tmp_path)
    assert out.stat().st_size > 0
