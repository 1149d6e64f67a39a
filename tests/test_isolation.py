"""The harness keeps DDS on loopback and the pure core free of bpy, mathutils and rclpy."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

from apollo_blender_ros.isolation import FASTDDS_PROFILE

PURE_IMPORT_CHECK = r"""
import importlib, pkgutil, sys
import apollo_blender_core
names = ["apollo_blender_core"]
for info in pkgutil.walk_packages(apollo_blender_core.__path__, "apollo_blender_core."):
    skip = ("apollo_blender_core.blender", "apollo_blender_core.prelude_bpy")
    if info.name.startswith(skip) or info.name.endswith("__main__"):
        continue
    names.append(info.name)
for name in names:
    importlib.import_module(name)
# resolve every lazy export too
for name in apollo_blender_core.__all__:
    getattr(apollo_blender_core, name)
leaked = sorted(m for m in ("bpy", "mathutils", "rclpy") if m in sys.modules)
print("checked", len(names), "modules; leaked:", leaked)
sys.exit(1 if leaked else 0)
"""


def test_pure_core_never_imports_bpy_mathutils_or_rclpy() -> None:
    result = subprocess.run([sys.executable, "-c", PURE_IMPORT_CHECK], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "leaked: []" in result.stdout


def test_ros_environment_is_loopback_only() -> None:
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_LOCALHOST_ONLY"] == "1"
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101
    assert os.path.isdir(os.environ["ROS_HOME"])
    assert os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)


def test_fastdds_profile_allows_only_loopback_udp() -> None:
    ns = {"d": "http://www.eprosima.com"}
    root = ET.parse(FASTDDS_PROFILE).getroot()
    descriptors = root.findall(".//d:transport_descriptor", ns)
    assert [d.findtext("d:type", namespaces=ns) for d in descriptors] == ["UDPv4"]
    addresses = [a.text for a in root.findall(".//d:interfaceWhiteList/d:address", ns)]
    assert addresses == ["127.0.0.1"]
    assert root.findtext(".//d:participant/d:rtps/d:useBuiltinTransports", namespaces=ns) == "false"


def test_parallel_processes_reserve_different_domains() -> None:
    script = "from apollo_blender_ros.isolation import reserve_domain_id; import sys, time; " \
             "print(reserve_domain_id(), flush=True); sys.stdin.read()"
    procs = [subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True) for _ in range(3)]
    try:
        domains = [int(p.stdout.readline()) for p in procs if p.stdout]
    finally:
        for p in procs:
            p.communicate("", timeout=30)
    assert len(set(domains)) == 3
    assert int(os.environ["ROS_DOMAIN_ID"]) not in domains  # this test process holds its own domain too


def test_stale_shm_sweep_keeps_files_in_use() -> None:
    from pathlib import Path

    from apollo_blender_ros.isolation import remove_stale_fastdds_files

    in_use = Path("/dev/shm/fastdds_apollo_test_in_use")
    stale = Path("/dev/shm/fastdds_apollo_test_stale")
    stale.write_bytes(b"x")
    with in_use.open("wb") as handle:
        handle.write(b"x")
        removed = remove_stale_fastdds_files({in_use, stale})
        assert removed == [stale]
        assert in_use.exists() and not stale.exists()
    in_use.unlink()
