"""The fenced code blocks of the README and docs/, the real inputs their snippets name, and a runner for them.

A block is run unless the line right before its fence is a marker:

- ``<!-- not run: REASON -->``: the block is skipped with that reason (ROS 2 workspace steps, outside tools);
- ``<!-- given: NAME, ... -->``: the block uses names it does not define; :data:`GIVEN` defines each from the
  real inputs before the block runs.

Every python block runs in a folder of its own holding :func:`write_inputs`'s files under the names the docs use
(``ur5.urdf``, ``robot.urdf``, ``run.bag``, ``run.mcap``, ``wrist1.dae``), with ``$APOLLO_ROBOTS_DIR`` at the
published UR5 URDD. Run as a script (``python doc_blocks.py JOBS RESULTS``), this module runs the blocks listed in
the JSON file JOBS one after the other in this process and writes, per block, None or the error, to RESULTS.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)\s*$")
MARKER = re.compile(r"^<!--\s*(not run|given):\s*(.*?)\s*-->$")
BPY_CODE = re.compile(r"^\s*(import bpy|from apollo_blender_core\.(prelude_bpy|blender)\b)", re.MULTILINE)
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint")

#: Names a ``<!-- given: ... -->`` block may use, each with the code that defines it in the block's folder.
GIVEN = {
    "raw_cdr_bytes": "from apollo_blender_core.session.sources.bags import open_bag\n"
                     "raw_cdr_bytes = next(d for t, _, d in open_bag('run.bag').messages() if t == '/joint_states')",
    "log_time_ns": "log_time_ns = 1_000_000_000",
    "data": "from pathlib import Path\ndata = Path('ur_description/meshes/ur5/visual/base.dae').read_bytes()",
}


@dataclass(frozen=True)
class Block:
    """One fenced code block: its page, the line of its opening fence, language, text and marker."""

    page: Path
    line: int
    language: str
    code: str
    marker: tuple[str, str] | None = None

    def name(self, root: Path) -> str:
        return f"{self.page.relative_to(root)}:{self.line}"

    @property
    def not_run(self) -> str | None:
        """The reason given by a ``not run`` marker, else None."""
        return self.marker[1] if self.marker and self.marker[0] == "not run" else None

    @property
    def given(self) -> list[str]:
        if not self.marker or self.marker[0] != "given":
            return []
        return [name.strip() for name in self.marker[1].split(",") if name.strip()]

    @property
    def needs_bpy(self) -> bool:
        return self.language == "python" and BPY_CODE.search(self.code) is not None

    def absent_modules(self) -> list[str]:
        """The outside packages this python block imports that this environment lacks (ours never count)."""
        import ast
        import importlib.util

        names = {"bpy"} if self.needs_bpy else set()  # our Blender modules import it
        for node in ast.walk(ast.parse(self.code)):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
        return sorted(name for name in names if not name.startswith("apollo_blender")
                      and importlib.util.find_spec(name) is None)


def fenced_blocks(page: Path) -> list[Block]:
    """Every fenced block of a Markdown page, in page order."""
    lines = page.read_text(encoding="utf-8").splitlines()
    blocks: list[Block] = []
    start = None
    for number, line in enumerate(lines):
        if start is None:
            match = FENCE.match(line)
            if match:
                start, language = number, match.group(1)
        elif line.strip() == "```":
            before = next((lines[i].strip() for i in range(start - 1, -1, -1) if lines[i].strip()), "")
            marker = MARKER.match(before)
            blocks.append(Block(page, start + 1, language, "\n".join(lines[start + 1:number]) + "\n",
                                (marker.group(1), marker.group(2)) if marker else None))
            start = None
    return blocks


@dataclass(frozen=True)
class Inputs:
    """The files the snippets name (in ``folder``) and the URDD library ``$APOLLO_ROBOTS_DIR`` points at."""

    folder: Path
    robots: Path
    ur_description: Path

    def placeholders(self) -> dict[str, str]:
        """Paths the docs write as examples -> the real folders they stand for."""
        return {"/src/ur_description": str(self.ur_description), "/path/to/apollo-resources/robots": str(self.robots)}


def write_inputs(folder: Path, shared: Path) -> Inputs:
    """Write the snippets' inputs into ``folder`` from the shared data set ``shared`` (``../shared/data``).

    ``ur5.urdf`` and ``robot.urdf``: the UR5 URDF, next to a ``ur_description`` link so its meshes resolve;
    ``run.bag``: a ROS 1 bag of two seconds of UR5 joint states and one cube marker; ``run.mcap``: that bag
    converted into a session by ``convert_bag`` (URDF and meshes embedded); ``wrist1.dae``: one UR5 mesh.
    """
    from apollo_blender_core.session.convert import convert_bag

    ur_description = shared / "urdf" / "ur5" / "ur_description"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ur_description").symlink_to(ur_description, target_is_directory=True)
    for name in ("ur5.urdf", "robot.urdf"):
        shutil.copyfile(ur_description / "urdf" / "ur5.urdf", folder / name)
    shutil.copyfile(ur_description / "meshes" / "ur5" / "visual" / "wrist1.dae", folder / "wrist1.dae")
    _write_ros1_bag(folder / "run.bag")
    convert_bag(folder / "run.bag", folder / "run.mcap", urdf=folder / "robot.urdf",
                package_paths={"ur_description": ur_description})
    return Inputs(folder, shared / "urdd" / "apollo-resources" / "robots", ur_description)


def _write_ros1_bag(path: Path) -> None:
    import numpy as np
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    T = store.types

    def header(ns: int, frame: str) -> Any:
        return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                                                      nanosec=ns % 10**9),
                                        frame_id=frame)

    cube = T["visualization_msgs/msg/Marker"](
        header=header(0, "base_link"), ns="doc", id=0, type=1, action=0,
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.4, y=0.2, z=0.3),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.1, z=0.1),
        color=T["std_msgs/msg/ColorRGBA"](r=0.9, g=0.2, b=0.1, a=1.0),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=[], colors=[],
        text="", mesh_resource="", mesh_use_embedded_materials=False)
    with Writer(path) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        markers = writer.add_connection("/visualization_marker", "visualization_msgs/msg/Marker", typestore=store)
        writer.write(markers, 10**9, bytes(store.serialize_ros1(cube, "visualization_msgs/msg/Marker")))
        for k in range(41):
            ns = 10**9 + k * 50_000_000
            positions = 0.5 * np.sin(np.linspace(0.5, 2.0, len(UR5_JOINTS)) * k / 10)
            msg = T["sensor_msgs/msg/JointState"](header=header(ns, ""), name=list(UR5_JOINTS), position=positions,
                                                  velocity=np.zeros(0), effort=np.zeros(0))
            writer.write(joints, ns, bytes(store.serialize_ros1(msg, "sensor_msgs/msg/JointState")))


def block_job(block: Block, root: Path, inputs: Inputs, work: Path) -> dict[str, Any]:
    """What the runner needs for one block: its name, code (placeholders replaced, givens first) and folder."""
    code = block.code
    for example, real in inputs.placeholders().items():
        code = code.replace(example, real)
    code = "".join(GIVEN[name] + "\n" for name in block.given) + code
    cwd = work / block.name(root).replace("/", "_").replace(":", "_")
    cwd.mkdir(parents=True)
    for item in inputs.folder.iterdir():
        if item.is_symlink() or item.is_dir():
            (cwd / item.name).symlink_to(item.resolve(), target_is_directory=item.is_dir())
        else:
            shutil.copyfile(item, cwd / item.name)  # a copy: a snippet may write a file of the same name
    return {"name": block.name(root), "code": code, "cwd": str(cwd), "bpy": block.needs_bpy}


def run_jobs(jobs_path: str, results_path: str) -> int:
    """Run each job's code in its folder, in a fresh namespace (and, for bpy jobs, a fresh empty scene)."""
    import os

    results: dict[str, str | None] = {}
    for job in json.loads(Path(jobs_path).read_text(encoding="utf-8")):
        os.chdir(job["cwd"])
        try:
            if job["bpy"]:
                import bpy

                bpy.ops.wm.read_factory_settings(use_empty=True)
            exec(compile(job["code"], job["name"], "exec"), {"__name__": "__doc_block__"})
            results[job["name"]] = None
        except BaseException:  # every failure is reported; the next block still runs
            results[job["name"]] = "".join(traceback.format_exc().splitlines(keepends=True)[-12:])
        # after every block, so that a runner stopped by a timeout still tells which blocks finished
        Path(results_path).write_text(json.dumps(results), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_jobs(sys.argv[1], sys.argv[2]))
