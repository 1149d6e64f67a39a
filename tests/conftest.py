"""Test harness: ROS network isolation for every test process, and access to the shared real-world data.

Isolation is applied at import time, before any test can import rclpy: loopback-only discovery, a loopback-only
Fast DDS profile, a fresh ROS_DOMAIN_ID for this process and a temporary ROS_HOME.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from apollo_blender_ros.isolation import fastdds_shm_files, isolate_ros_network, remove_stale_fastdds_files

ROS_ENV = isolate_ros_network(keep_domain=False)
_SHM_BEFORE = fastdds_shm_files()

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("APOLLO_SHARED_DATA", ROOT.parent / "shared" / "data"))


def shared_data(*parts: str) -> Path:
    """Path into ../shared/data; skips the calling test with a reason when the data set is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"needs the shared test data at {path} (not shipped with the project)")
    return path


@pytest.fixture
def ros_env() -> dict[str, str]:
    """The isolated ROS environment of this test process, for subprocesses that must share its domain."""
    env = dict(os.environ)
    env.update(ROS_ENV)
    return env


@pytest.fixture(scope="session", autouse=True)
def _cleanup_ros_leftovers() -> Iterator[None]:
    yield
    # only segments this run created and no live process still uses (other runs may share the machine)
    remove_stale_fastdds_files(fastdds_shm_files() - _SHM_BEFORE)
    shutil.rmtree(ROS_ENV["ROS_HOME"], ignore_errors=True)
