"""Replay planning: time -> frames, joint-space resampling, bases from TF, bad input reported not crashed on."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.replay_plan import ReplayOptions, frame_stamps, plan_replay, resample_positions
from apollo_blender_core.session.decode.tf import TFBuffer, TFSamples
from apollo_blender_core.urdd.robots import load_robot

S = 1_000_000_000

WHEEL_URDF = """<robot name="cart">
  <link name="base_link"/><link name="wheel"/><link name="arm"/>
  <joint name="wheel_joint" type="continuous"><parent link="base_link"/><child link="wheel"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="arm_joint" type="revolute"><parent link="base_link"/><child link="arm"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""


@dataclass
class Trajectory:
    stamps_ns: np.ndarray
    names: list[str]
    positions: np.ndarray


@dataclass
class SessionData:
    """The fields of apollo_blender_core.session.Session that planning reads."""

    start_ns: int
    end_ns: int
    joint_states: Trajectory | None
    tf: TFBuffer | None = None
    markers: list[Any] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    topics: dict[str, Any] = field(default_factory=dict)


def sliding_tf() -> TFBuffer:
    """Real TF: `base_link` moves along x at 1 m/s in `odom`, sampled from t = 1 s to 3 s."""
    t = np.array([1, 2, 3]) * S
    samples = TFSamples(log_ns=t, header_ns=t, parent=["odom"] * 3, child=["base_link"] * 3,
                        translation=np.stack([t / S, np.zeros(3), np.zeros(3)], axis=1).astype(np.float64),
                        rotation=np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    return TFBuffer(dynamic=samples)


@pytest.fixture(scope="module")
def cart() -> Any:
    return load_robot(WHEEL_URDF)


def test_frame_stamps_follow_fps_and_speed() -> None:
    np.testing.assert_array_equal(frame_stamps(10, 10 + S, 4), 10 + np.array([0, 0.25, 0.5, 0.75, 1.0]) * S)
    np.testing.assert_array_equal(frame_stamps(0, S, 2, speed=0.5), [0, S // 4, S // 2, 3 * S // 4, S])
    assert frame_stamps(5, 5, 30).tolist() == [5]
    assert frame_stamps(0, S + 1, 1).tolist() == [0, S, 2 * S]  # the last frame reaches the end: final state shown
    with pytest.raises(ReplayError, match="before it starts"):
        frame_stamps(2, 1, 30)


def test_resample_interpolates_holds_gaps_and_never_extrapolates() -> None:
    t = np.array([1, 2, 5]) * S
    x = np.array([[0.0], [1.0], [3.0]])
    frames = np.array([0, 1, 1.5, 2, 3, 5, 6]) * S
    out, has = resample_positions(t, x, frames.astype(np.int64), max_gap_ns=2 * S)
    # before the first sample: held; 1..2 s interpolated; 2..5 s (3 s gap > 2 s) held; after the end: held
    np.testing.assert_allclose(out[:, 0], [0, 0, 0.5, 1, 1, 3, 3])
    assert has.tolist() == [True]


def test_resample_unwraps_continuous_joints() -> None:
    t = np.array([0, 1, 2]) * S
    x = np.array([[3.0, 3.0], [-3.0, -3.0], [-2.5, -2.5]])  # +0.28 rad across the wrap, not -6
    out, _ = resample_positions(t, x, np.array([S // 2]), continuous=[True, False], max_gap_ns=2 * S)
    np.testing.assert_allclose(out[0, 0], 3.0 + (2 * np.pi - 6.0) / 2)
    np.testing.assert_allclose(out[0, 1], 0.0)


def test_plan_resamples_robot_and_sets_frames(cart: Any) -> None:
    traj = Trajectory(np.array([0, S, 2 * S]), ["arm_joint", "wheel_joint"],
                      np.array([[0.0, 0.0], [1.0, 3.0], [2.0, 6.0]]))
    plan = plan_replay(SessionData(0, 2 * S, traj), cart, ReplayOptions(fps=4))
    assert plan.num_frames == 9 and plan.frame_numbers[0] == 1 and plan.frame_end == 9
    motion = plan.robots[0]
    arm, wheel = cart.dof_names.index("arm_joint"), cart.dof_names.index("wheel_joint")
    np.testing.assert_allclose(motion.q[:, arm], np.arange(9) * 0.25)
    np.testing.assert_allclose(motion.q[:, wheel], np.arange(9) * 0.75)  # steps < pi: unwrap keeps them
    assert motion.matched_names == ["wheel_joint", "arm_joint"] or set(motion.matched_names) == {"wheel_joint",
                                                                                                  "arm_joint"}
    assert plan.problems == []


def test_window_and_speed_options(cart: Any) -> None:
    traj = Trajectory(np.array([0, 10 * S]), ["arm_joint"], np.array([[0.0], [1.0]]))
    options = ReplayOptions(fps=1, start_s=2, end_s=4, speed=0.5, max_gap_s=20)
    plan = plan_replay(SessionData(0, 10 * S, traj), cart, options)
    np.testing.assert_array_equal(plan.stamps_ns, np.arange(2 * S, 4 * S + 1, S // 2))
    np.testing.assert_allclose(plan.robots[0].q[:, cart.dof_names.index("arm_joint")], [0.2, 0.25, 0.3, 0.35, 0.4])


def test_bad_options_are_clear() -> None:
    for kwargs, message in [({"fps": 0}, "fps"), ({"speed": -1}, "speed"), ({"start_s": 3, "end_s": 1}, "after"),
                            ({"start_s": float("nan")}, "start")]:
        with pytest.raises(ReplayError, match=message):
            ReplayOptions(**kwargs)
    with pytest.raises(ReplayError, match="past the end"):
        plan_replay(SessionData(0, S, None), None, ReplayOptions(start_s=5))


def test_non_monotonic_and_non_finite_samples_are_repaired_with_warnings(cart: Any) -> None:
    traj = Trajectory(np.array([2 * S, 0, S, 3 * S]), ["arm_joint"], np.array([[2.0], [0.0], [np.inf], [np.nan]]))
    plan = plan_replay(SessionData(0, 3 * S, traj), cart, ReplayOptions(fps=2, max_gap_s=5))
    q = plan.robots[0].q[:, cart.dof_names.index("arm_joint")]
    np.testing.assert_allclose(q, [0, 0.5, 1.0, 1.5, 2.0, 2.0, 2.0])
    assert any("not monotonic" in p for p in plan.problems)
    assert any("2 non-finite" in p and "arm_joint" in p for p in plan.problems)


def test_no_joint_states_and_unmatched_names_are_reported(cart: Any) -> None:
    plan = plan_replay(SessionData(0, S, None), cart)
    assert any("no joint states" in p for p in plan.problems)
    np.testing.assert_allclose(plan.robots[0].q, 0)
    traj = Trajectory(np.array([0, S]), ["elbow", "shoulder"], np.ones((2, 2)))
    plan = plan_replay(SessionData(0, S, traj), cart)
    assert any("match no joint of robot 'cart'" in p and "elbow" in p for p in plan.problems)
    traj = Trajectory(np.array([0, S]), ["arm_joint", "stranger"], np.ones((2, 2)))
    plan = plan_replay(SessionData(0, S, traj), cart)
    assert any("not in the robot model" in p and "stranger" in p for p in plan.problems)


def test_mobile_base_from_tf(cart: Any) -> None:
    plan = plan_replay(SessionData(0, 3 * S, None, tf=sliding_tf()), cart, ReplayOptions(fps=2))
    motion = plan.robots[0]
    assert plan.fixed_frame == "odom" and motion.base_from_tf
    # TF holds its first transform before it starts (no extrapolation), then interpolates
    np.testing.assert_allclose(motion.T_fixed_root[:, 0, 3], [1, 1, 1, 1.5, 2, 2.5, 3])


def test_unknown_fixed_frame_is_an_error(cart: Any) -> None:
    with pytest.raises(ReplayError, match=r"fixed frame 'nowhere'.*odom"):
        plan_replay(SessionData(0, S, None, tf=sliding_tf()), cart, ReplayOptions(fixed_frame="nowhere"))


def test_several_robots_each_take_their_joints(cart: Any) -> None:
    other = load_robot(WHEEL_URDF.replace('name="cart"', 'name="other"').replace("arm_joint", "arm2_joint"))
    traj = Trajectory(np.array([0, S]), ["arm_joint", "arm2_joint"], np.array([[0.0, 0.0], [1.0, -1.0]]))
    plan = plan_replay(SessionData(0, S, traj), [cart, other], ReplayOptions(fps=2))
    np.testing.assert_allclose(plan.robots[0].q[:, cart.dof_names.index("arm_joint")], [0, 0.5, 1])
    np.testing.assert_allclose(plan.robots[1].q[:, other.dof_names.index("arm2_joint")], [0, -0.5, -1])
    assert not any("not in the robot model" in p for p in plan.problems)
