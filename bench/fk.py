"""Forward kinematics throughput: apollo_blender's batched FK beside pinocchio's per-configuration loop.

Run: ``.venv/bin/python bench/fk.py`` (about a minute) or ``--quick``. For UR5 and PR2 (../shared/data) it prints
configurations per second for batch sizes 1, 1k and 100k, and pinocchio (the ``pin`` wheel, C++) looping over
configurations in the same process, two ways: computing only (``forwardKinematics`` + ``updateFramePlacements``),
and computing plus copying every link pose into a numpy array (the same output ``Robot.fk`` returns). Each figure
is the best of several rounds of process CPU time, so that other load on a shared machine disturbs it less; the
ratio is ours / theirs.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from apollo_blender_core.model.robot import Robot  # noqa: E402
from apollo_blender_core.urdd.robots import load_robot  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "urdf"
ROBOTS = {
    "ur5": DATA / "ur5" / "ur_description" / "urdf" / "ur5.urdf",
    "pr2": DATA / "pr2" / "moveit_resources_pr2_description" / "urdf" / "robot.xml",
}


def best_time(func: Callable[[], Any], repeats: int, rounds: int) -> float:
    """CPU seconds of this process per call: the best of ``rounds`` means over ``repeats`` calls.

    CPU time rather than wall time, so that other work on a shared machine (waiting for a core) counts less.
    """
    func()
    times = []
    for _ in range(rounds):
        start = time.process_time()
        for _ in range(repeats):
            func()
        times.append((time.process_time() - start) / repeats)
    return min(times)


def random_q(robot: Robot, count: int, seed: int = 0) -> np.ndarray:
    low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return np.random.default_rng(seed).uniform(low, high, size=(count, robot.num_dofs))


class PinocchioLoop:
    """pinocchio FK looped over configurations from Python, fed with our joint values."""

    def __init__(self, robot: Robot) -> None:
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromXML(robot.urdf_xml)
        self.data = self.model.createData()
        self.frame_ids = [self.model.getFrameId(name, pin.BODY) for name in robot.link_names]
        self.robot = robot

    def to_pinocchio(self, q: np.ndarray) -> list[np.ndarray]:
        values = self.robot.joint_values(q)
        result = []
        for row in values:
            q_pin = self.pin.neutral(self.model)
            for j, joint in enumerate(self.robot.joints):
                if joint.type == "fixed":
                    continue
                joint_model = self.model.joints[self.model.getJointId(joint.name)]
                if joint_model.nq == 1:
                    q_pin[joint_model.idx_q] = row[j]
                else:
                    q_pin[joint_model.idx_q:joint_model.idx_q + 2] = [np.cos(row[j]), np.sin(row[j])]
            result.append(q_pin)
        return result

    def compute(self, configurations: list[np.ndarray]) -> None:
        fk, frames = self.pin.forwardKinematics, self.pin.updateFramePlacements
        model, data = self.model, self.data
        for q_pin in configurations:
            fk(model, data, q_pin)
            frames(model, data)

    def compute_poses(self, configurations: list[np.ndarray]) -> np.ndarray:
        fk, frames = self.pin.forwardKinematics, self.pin.updateFramePlacements
        model, data, ids = self.model, self.data, self.frame_ids
        out = np.empty((len(configurations), len(ids), 4, 4))
        for i, q_pin in enumerate(configurations):
            fk(model, data, q_pin)
            frames(model, data)
            oMf = data.oMf
            for k, fid in enumerate(ids):
                out[i, k] = oMf[fid].homogeneous
        return out


def bench_robot(name: str, batches: list[int], rounds: int, have_pinocchio: bool, quick: bool) -> None:
    path = ROBOTS[name]
    if not path.exists():
        print(f"{name}: {path} is absent (needs ../shared/data); skipped")
        return
    robot = load_robot(path)
    pin_rate = pin_poses_rate = float("nan")
    if have_pinocchio:
        loop = PinocchioLoop(robot)
        sample = random_q(robot, 500 if quick else 2000, seed=1)
        configurations = loop.to_pinocchio(sample)
        pin_rate = len(configurations) / best_time(lambda: loop.compute(configurations), 1, rounds)
        pin_poses_rate = len(configurations) / best_time(lambda: loop.compute_poses(configurations), 1, rounds)
        error = np.abs(loop.compute_poses(configurations[:50]) - robot.fk(sample[:50])).max()
        assert error < 1e-9, f"FK disagrees with pinocchio by {error}"
    for batch in batches:
        q = random_q(robot, batch, seed=2)
        q_call = q[0] if batch == 1 else q
        repeats = max(1, 3000 // batch)
        runs = rounds if batch < 100_000 else 3
        rows = [(f"{batch}", best_time(lambda q_call=q_call: robot.fk(q_call), repeats, runs))]
        if batch == batches[-1]:
            # Fresh memory for a large result costs the kernel a lot here; out= reuses one array.
            out = robot.fk(q_call)
            reuse = best_time(lambda q_call=q_call, out=out: robot.fk(q_call, out=out), repeats, runs)
            rows.append((f"{batch}*", reuse))
        for label, per_call in rows:
            rate = batch / per_call
            print(f"{name:<5} {label:>7} {rate:>12,.0f} {1e6 / rate:>8.2f} | {pin_rate:>10,.0f} "
                  f"{rate / pin_rate:>6.2f} | {pin_poses_rate:>10,.0f} {rate / pin_poses_rate:>6.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="batches 1, 1k, 10k and fewer rounds (~15 s)")
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    args = parser.parse_args(argv)
    batches = [1, 1_000, 10_000] if args.quick else [1, 1_000, 100_000]
    rounds = 3 if args.quick else 5
    try:
        import pinocchio  # noqa: F401

        have_pinocchio = True
    except ImportError:
        have_pinocchio = False
        print("pinocchio is not installed: printing apollo_blender's figures only")

    header = (f"{'robot':<5} {'batch':>7} {'ours cfg/s':>12} {'us/cfg':>8} | {'pin cfg/s':>10} {'ratio':>6} | "
              f"{'pin+poses':>10} {'ratio':>6}")
    print(header)
    print("-" * len(header))
    for name in args.robots:
        bench_robot(name, batches, rounds, have_pinocchio, args.quick)
    print("*: writing into a reused array (Robot.fk(q, out=...)) instead of fresh memory")
    print("ratio > 1: apollo_blender's batched FK is faster per configuration than pinocchio's Python loop "
          "(pin: compute only; pin+poses: also copying every link pose to numpy, the same output as Robot.fk)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
