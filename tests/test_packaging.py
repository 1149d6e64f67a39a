"""What the installed distribution offers: its console scripts run, and the ROS side's subcommands reach
``apollo-blender`` through the ``apollo_blender.commands`` entry points (the core never names them)."""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
from importlib.metadata import distribution, entry_points
from pathlib import Path

import pytest

from apollo_blender_core.cli import COMMAND_ENTRY_POINTS


def _script(name: str) -> str:
    script = shutil.which(name, path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip(f"{name} is not installed next to {sys.executable}")
    return script


def test_the_console_scripts_point_at_functions_that_exist() -> None:
    scripts = {ep.name: ep for ep in distribution("apollo_blender").entry_points if ep.group == "console_scripts"}
    assert {"apollo-blender", "apollo-blender-record", "recorder", "demo_publisher"} <= set(scripts)
    ros_nodes = ("apollo_blender_ros.recorder:", "apollo_blender_ros.demo.publisher:")  # these import rclpy
    has_rclpy = importlib.util.find_spec("rclpy") is not None
    for ep in scripts.values():
        if has_rclpy or not ep.value.startswith(ros_nodes):
            assert callable(ep.load()), ep


def test_apollo_blender_help_lists_every_command_including_the_demo() -> None:
    result = subprocess.run([_script("apollo-blender"), "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    for command in ("robot", "urdd", "session", "replay", "demo"):
        assert f"    {command}" in result.stdout, command


def test_the_demo_registers_through_the_entry_point_group() -> None:
    (demo,) = [ep for ep in entry_points(group=COMMAND_ENTRY_POINTS) if ep.name == "demo"]
    assert demo.value == "apollo_blender_ros.demo.command:register"
    subparsers = argparse.ArgumentParser().add_subparsers()
    demo.load()(subparsers)
    assert "demo" in subparsers.choices
