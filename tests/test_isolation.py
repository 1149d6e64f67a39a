"""The harness keeps DDS on loopback; the source keeps its layers (pure core free of bpy, mathutils and rclpy, the
core free of the ROS side, the Blender layer free of sessions) and has no import cycles, between modules or
packages."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from support.import_graph import ImportGraph, import_cycles, layer_violations, package_cycles

from apollo_blender_ros.isolation import FASTDDS_PROFILE

ROOT = Path(__file__).resolve().parents[1]

PURE_IMPORT_CHECK = r"""
import importlib, pkgutil, sys
import apollo_blender_core
SKIP = ("apollo_blender_core.blender", "apollo_blender_core.prelude_bpy")
names = []
def visit(package):
    # walk by hand: pkgutil.walk_packages would import the skipped Blender packages to look inside them
    names.append(package.__name__)
    for info in pkgutil.iter_modules(package.__path__, package.__name__ + "."):
        if info.name.startswith(SKIP) or info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        if info.ispkg:
            visit(module)
        else:
            names.append(info.name)
visit(apollo_blender_core)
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


@pytest.fixture(scope="module")
def source_graph() -> ImportGraph:
    return ImportGraph(ROOT)


def test_the_import_graph_reads_the_whole_source(source_graph: ImportGraph) -> None:
    # guards the checks below against reading nothing: both packages, statement and lazy-table imports
    on_disk = {p for package in ("apollo_blender_core", "apollo_blender_ros") for p in (ROOT / package).rglob("*.py")}
    assert {ROOT / path for path in source_graph.modules.values()} == on_disk
    edges = source_graph.edges()
    assert "apollo_blender_core.session" in edges["apollo_blender_core"]  # through _LAZY
    assert "apollo_blender_core.errors" in edges["apollo_blender_core.model.robot"]
    assert any(imp.target == "bpy" for imp in source_graph.imports if imp.importer.startswith(
        "apollo_blender_core.blender."))
    assert any(imp.target == "rclpy" for imp in source_graph.imports if imp.importer.startswith("apollo_blender_ros"))


def test_the_source_keeps_its_layers(source_graph: ImportGraph) -> None:
    problems = layer_violations(source_graph)
    assert not problems, "imports across the layers:\n" + "\n".join(problems)


def test_the_source_has_no_import_cycles(source_graph: ImportGraph) -> None:
    cycles = import_cycles(source_graph)
    assert not cycles, "import cycles (lazy imports included):\n" + "\n".join(cycles)


def test_the_source_has_no_package_cycles(source_graph: ImportGraph) -> None:
    cycles = package_cycles(source_graph)
    assert not cycles, "package cycles (lazy imports included):\n" + "\n".join(cycles)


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
