"""The figure's plan (pure): instants snapped to replay frames, ghosts posed by the robot's forward kinematics at
their instant (checked against an independently loaded robot at the session's joint values), gradient and fade,
ghosted links, strips and views with their cameras and labels, the default figure trail (a fixed arm's tool, a
mobile base), the legend, and clear errors for bad options."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_session import display_message, write_robot_session
from support.drive_session import write_drive
from support.robots import ARM_URDF
from support.ros_messages import S, T, cdr, joint_state

from apollo_blender_core.errors import FigureError, OptionError, URDFError
from apollo_blender_core.model.colors import color_map_linear, srgb_to_linear
from apollo_blender_core.planning.displays.trajectories import EARLY_COLOR, LATE_COLOR
from apollo_blender_core.planning.figure.model import FigureOptions
from apollo_blender_core.planning.figure.plan import (
    FADE_ALPHA,
    FIGURE_CAMERA,
    figure_instants,
    figure_points,
    figure_span,
    frame_times_s,
    parse_gradient,
    plan_figure,
    time_label_decimals,
)
from apollo_blender_core.planning.legend import legend_entries
from apollo_blender_core.planning.picture import FRAME_MARGIN
from apollo_blender_core.planning.replay_plan import ReplayOptions
from apollo_blender_core.planning.scene_geometry import lens_tangents, project_points
from apollo_blender_core.planning.scene_plan import ScenePlan, plan_scene
from apollo_blender_core.planning.trails import TRAIL_KIND, figure_trail_frames, tool_link, trail_frame
from apollo_blender_core.session import SessionWriter
from apollo_blender_core.urdd.robots import load_robot

T0 = 1_700_000_000 * S
SECONDS = 2.0
#: the three-joint arm (support.robots) with leaves added: the tool (3 moving joints, far from the elbow), a finger
#: (3 moving joints, near the elbow) and a sensor (2 moving joints, far out on the forearm): the tool is the leaf
#: with the most moving joints that travels furthest
ARM = ARM_URDF.replace("</robot>", """  <link name="finger"/><link name="tool"/><link name="sensor"/>
  <joint name="flange" type="fixed"><parent link="hand"/><child link="tool"/><origin xyz="0.1 0 0.05"/></joint>
  <joint name="pinch" type="revolute"><parent link="fore"/><child link="finger"/><axis xyz="0 0 1"/>
    <origin xyz="0.02 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="mount" type="fixed"><parent link="fore"/><child link="sensor"/><origin xyz="1.5 0 0"/></joint>
</robot>""")
#: joint values are these rates times the seconds since the start: linear, so any interpolation of them is exact
RATES = {"shoulder": 0.6, "elbow": -0.4, "wrist": 1.1, "pinch": 0.3}


def write_arm(path: Path) -> Path:
    """A fixed arm's session: its description, then joint states at 10 Hz over :data:`SECONDS`."""
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, cdr(T["std_msgs/msg/String"](data=ARM), "std_msgs/msg/String"), T0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(int(SECONDS * 10) + 1):
            t = T0 + k * S // 10
            writer.write(js, joint_state(t, list(RATES), [rate * k / 10 for rate in RATES.values()]), t)
    return path


def arm_plan(tmp_path: Path, options: ReplayOptions | None = None) -> ScenePlan:
    return plan_scene(write_arm(tmp_path / "arm.mcap"), options, cache_dir=tmp_path / "cache", still=True,
                      default_trails="figure")


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory) -> ScenePlan:
    return arm_plan(tmp_path_factory.mktemp("arm"))


@pytest.fixture(scope="module")
def mobile(tmp_path_factory: pytest.TempPathFactory) -> ScenePlan:
    """The display session's robot: ``base_link`` slides 1 m along x of ``odom`` in 2 s, its shoulder turns at
    0.5 rad/s; one point cloud topic."""
    folder = tmp_path_factory.mktemp("mobile")
    topics = {"/points": ("sensor_msgs/msg/PointCloud2", lambda ns, k: display_message("/points", ns, k))}
    session = write_robot_session(folder / "mobile.mcap", topics, [T0 + round(t * S) for t in (0.21, 0.71, 1.21)])
    return plan_scene(session, cache_dir=folder / "cache", still=True, default_trails="figure")


def expected_arm_poses(time_s: float, links: tuple[str, ...]) -> np.ndarray:
    """The arm's link poses at ``time_s`` from an independently loaded model at the session's joint values."""
    robot = load_robot(ARM)
    q = np.zeros(robot.num_dofs)
    for name, rate in RATES.items():
        q[robot.dof_index(name)] = rate * time_s
    poses = robot.fk(q)
    return np.stack([poses[robot.link_index(link)] for link in links])


def test_ghosts_are_evenly_spaced_over_the_frames_first_and_last_included(arm: ScenePlan) -> None:
    figure = plan_figure(arm, FigureOptions(ghosts=5))
    times = frame_times_s(arm.replay)
    assert arm.replay.num_frames == 61 and times[0] == 0.0 and times[-1] == pytest.approx(SECONDS)
    assert [g.frame for g in figure.ghosts] == [1, 16, 31, 46, 61]  # frames 0, 15, 30, 45, 60 of the replay
    np.testing.assert_allclose([g.time_s for g in figure.ghosts], times[[0, 15, 30, 45, 60]])
    assert figure.kind == "ghosts" and len(figure.panels) == 1 and figure.panels[0].frame == 61
    assert {g.panels for g in figure.ghosts} == {(0,)}
    assert plan_figure(arm, FigureOptions(ghosts=1)).ghosts[0].frame == 61  # one ghost: the last instant


def test_each_ghost_is_the_forward_kinematics_of_its_instant(arm: ScenePlan) -> None:
    figure = plan_figure(arm, FigureOptions(at_s=(0.27, 1.0, 1.93)))
    assert [g.frame for g in figure.ghosts] == [9, 31, 59]  # 0.27 s -> 0.2667 (frame 8 of the replay), ...
    for ghost in figure.ghosts:
        assert ghost.time_s == pytest.approx(round(ghost.time_s * 30) / 30, abs=1e-9)  # a frame's time
        np.testing.assert_allclose(ghost.T_world_link, expected_arm_poses(ghost.time_s, ghost.links), atol=1e-6)
    assert figure.ghosts[0].links == tuple(load_robot(ARM).link_names)


def test_a_mobile_robots_ghosts_stand_where_tf_put_its_base(mobile: ScenePlan) -> None:
    figure = plan_figure(mobile, FigureOptions(ghosts=3))
    assert [g.time_s for g in figure.ghosts] == pytest.approx([0.0, 1.0, 2.0])
    for ghost in figure.ghosts:
        base = ghost.T_world_link[ghost.links.index("base_link")]
        np.testing.assert_allclose(base[:3, 3], [0.5 * ghost.time_s, 0.0, 0.0], atol=1e-6)
        upper = ghost.T_world_link[ghost.links.index("upper")]
        angle = 0.5 * ghost.time_s  # the shoulder turns about y at 0.5 rad/s
        np.testing.assert_allclose(upper[:3, :3], [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0],
                                                   [-np.sin(angle), 0, np.cos(angle)]], atol=1e-6)


def test_instants_snap_to_the_nearest_frame_and_outside_ones_name_the_span(tmp_path: Path) -> None:
    plan = arm_plan(tmp_path, ReplayOptions(start_s=0.5, end_s=1.5))
    times = frame_times_s(plan.replay)
    assert times[0] == pytest.approx(0.5) and times[-1] == pytest.approx(1.5)
    instants = figure_instants(plan.replay, FigureOptions(strip_s=(1.5, 0.52, 1.0)))
    np.testing.assert_array_equal(instants.indices, [30, 1, 15])  # a strip keeps the order given
    np.testing.assert_allclose(instants.times_s, times[[30, 1, 15]])
    figure = plan_figure(plan, FigureOptions(strip_s=(0.5, 1.0)))
    for ghost in figure.ghosts:
        np.testing.assert_allclose(ghost.T_world_link, expected_arm_poses(ghost.time_s, ghost.links), atol=1e-6)
    with pytest.raises(OptionError, match=r"--at 0.3 s is outside the figure's span 0.500..1.500 s"):
        figure_instants(plan.replay, FigureOptions(at_s=(1.0, 0.3)))
    with pytest.raises(OptionError, match=r"--strip 1.6 s is outside"):
        figure_instants(plan.replay, FigureOptions(strip_s=(1.6,)))
    merged = figure_instants(plan.replay, FigureOptions(at_s=(1.0, 1.01)))
    assert merged.indices.tolist() == [15] and "same replay frame" in merged.notes[0]


def test_the_span_the_replay_needs(tmp_path: Path) -> None:
    assert figure_span(FigureOptions()) == (None, None)
    assert figure_span(FigureOptions(from_s=1.0, to_s=3.0, ghosts=4)) == (1.0, 3.0)
    assert figure_span(FigureOptions(at_s=(2.0, 0.5, 1.0))) == (0.5, 2.0)
    assert figure_span(FigureOptions(strip_s=(0.5, 2.5), to_s=4.0)) == (None, 4.0)  # a strip: the run so far
    assert figure_span(FigureOptions(strip_s=(2.5, 0.5))) == (None, 2.5)
    assert figure_span(FigureOptions(strip_s=(0.5, 2.5), from_s=0.2)) == (0.2, 2.5)
    assert figure_span(FigureOptions(strip_s=(0.0,))) == (None, None)
    assert figure_span(FigureOptions(at_s=(1.5,))) == (None, 1.5)  # one instant: the run up to it
    assert figure_span(FigureOptions(at_s=(0.0,))) == (0.0, None)
    with pytest.raises(OptionError, match="at least one instant"):
        figure_span(FigureOptions(strip_s=()))
    with pytest.raises(OptionError, match="must be after --from"):
        figure_span(FigureOptions(from_s=2.0, to_s=1.0))
    with pytest.raises(OptionError, match="seconds >= 0"):
        figure_span(FigureOptions(at_s=(-1.0,)))


def test_the_gradient_runs_from_the_first_colour_to_the_last(arm: ScenePlan) -> None:
    default = plan_figure(arm, FigureOptions(ghosts=4))
    np.testing.assert_allclose(default.ghosts[0].color, EARLY_COLOR)
    np.testing.assert_allclose(default.ghosts[-1].color, LATE_COLOR)
    figure = plan_figure(arm, FigureOptions(ghosts=3, gradient=("#ff0000", "#0000ff")))
    colors = np.array([g.color for g in figure.ghosts])
    np.testing.assert_allclose(colors, [[1, 0, 0, 1], [0.5, 0, 0.5, 1], [0, 0, 1, 1]], atol=1e-6)  # linear RGB
    assert [g.alpha for g in figure.ghosts] == [1.0, 1.0, 1.0]
    grey = plan_figure(arm, FigureOptions(ghosts=2, gradient=("#808080", "#fff")))
    np.testing.assert_allclose(grey.ghosts[0].color[:3], srgb_to_linear([128 / 255] * 3)[:3], atol=1e-6)
    assert grey.ghosts[0].color[0] < 0.25  # sRGB mid grey is about 0.22 linear
    assert parse_gradient("#1a5bf2:#f24d1a") == ("#1a5bf2", "#f24d1a")
    for bad in ("#ff0000", "red:blue", "#ff0000:#00ff00:#0000ff", ":#fff"):
        with pytest.raises(OptionError, match="--gradient"):
            parse_gradient(bad)


def test_one_instant_keeps_the_robots_colours_unless_a_gradient_is_given(arm: ScenePlan) -> None:
    views = plan_figure(arm, FigureOptions(at_s=(1.0,), views=("iso", "top")))
    assert [g.color for g in views.ghosts] == [None] and all("ghost" not in bar.title for bar in views.legend)
    given = plan_figure(arm, FigureOptions(ghosts=1, gradient=("#ff0000", "#0000ff")))
    np.testing.assert_allclose(given.ghosts[0].color, [1, 0, 0, 1], atol=1e-6)


def test_fade_keeps_the_robots_colours_and_makes_older_copies_more_transparent(arm: ScenePlan) -> None:
    figure = plan_figure(arm, FigureOptions(ghosts=4, fade=True))
    alphas = [g.alpha for g in figure.ghosts]
    assert all(g.color is None for g in figure.ghosts)
    assert alphas[0] == pytest.approx(FADE_ALPHA) and alphas[-1] == 1.0 and np.all(np.diff(alphas) > 0)
    assert [bar.title for bar in figure.legend] == ["time, s"]  # the trail's; no gradient to explain


def test_ghost_links_are_drawn_at_every_instant_and_the_rest_once(arm: ScenePlan) -> None:
    figure = plan_figure(arm, FigureOptions(ghosts=3, ghost_links="upper|fore"))
    assert [g.links for g in figure.ghosts[:-1]] == [("upper", "fore")] * 2
    assert figure.ghosts[-1].links == tuple(load_robot(ARM).link_names)
    for ghost in figure.ghosts:
        np.testing.assert_allclose(ghost.T_world_link, expected_arm_poses(ghost.time_s, ghost.links), atol=1e-6)
    with pytest.raises(OptionError, match=r"--ghost-links 'gripper' matches no link; links: base, upper, fore"):
        plan_figure(arm, FigureOptions(ghost_links="gripper"))
    with pytest.raises(OptionError, match=r"--ghost-links '\(upper' is not a regular expression"):
        plan_figure(arm, FigureOptions(ghost_links="(upper"))


def test_strip_panels_share_one_camera_and_are_labelled_with_their_time(arm: ScenePlan) -> None:
    figure = plan_figure(arm, FigureOptions(strip_s=(0.5, 1.0, 1.5), labels=("a", "b")))
    assert figure.kind == "strip" and [c.name for c in figure.cameras] == [FIGURE_CAMERA]
    assert {p.camera for p in figure.panels} == {FIGURE_CAMERA}
    assert [p.label for p in figure.panels] == ["t = 0.5 s", "t = 1.0 s", "t = 1.5 s"]
    assert [p.caption for p in figure.panels] == ["a", "b", ""]
    assert [p.frame for p in figure.panels] == [16, 31, 46]
    assert [g.panels for g in figure.ghosts] == [(0,), (1,), (2,)]
    assert all(g.color is None and g.alpha == 1.0 for g in figure.ghosts)  # a strip shows the robot as it is
    assert figure.layout.columns == 3 and figure.layout.label_lines == 2
    assert figure.cameras[0].resolution == figure.layout.panel_px
    close = plan_figure(arm, FigureOptions(strip_s=(1.0, 1.0333)))
    assert [p.label for p in close.panels] == ["t = 1.00 s", "t = 1.03 s"]
    assert time_label_decimals([0.0, 0.1, 0.2]) == 1 and time_label_decimals([1.0, 1.0333, 1.0334]) == 3
    with pytest.raises(OptionError, match="--labels gives 4 captions for 3 panels"):
        plan_figure(arm, FigureOptions(strip_s=(0.5, 1.0, 1.5), labels=("a", "b", "c", "d")))


def test_panels_are_shaped_like_what_they_frame(arm: ScenePlan) -> None:
    tall = plan_figure(arm, FigureOptions(ghosts=4)).layout.panel_px
    assert tall[0] == tall[1]  # the arm with its long sensor mount stands taller than wide: a ghost panel is square
    figure = plan_figure(arm, FigureOptions(strip_s=(0.5, 1.5)))
    (camera,) = figure.cameras
    width, height = figure.layout.panel_px
    assert camera.resolution == (width, height) and 0.75 < width / height < 1.0  # a strip's may stand upright
    tx, ty = lens_tangents(camera.lens_mm, 36.0, width, height)
    seen = project_points(figure_points(arm, figure.ghosts), camera.placement, tx, ty)
    filled = np.ptp(seen, axis=0) / 2  # share of the picture's width and height the figure spans
    assert np.max(filled) == pytest.approx(1 - 2 * FRAME_MARGIN, abs=1e-6) and np.min(filled) > 0.75


def inside(camera: Any, points: np.ndarray) -> bool:
    """Whether every point lies in ``camera``'s picture."""
    placement, (width, height) = camera.placement, camera.resolution
    if camera.orthographic:
        local = (points - placement.location) @ placement.rotation
        half_w = 0.5 * placement.ortho_scale * (1 if width >= height else width / height)
        half_h = half_w * height / width
        return bool(np.all(np.abs(local[:, 0]) <= half_w) and np.all(np.abs(local[:, 1]) <= half_h)
                    and np.all(-local[:, 2] > placement.clip_start) and np.all(-local[:, 2] < placement.clip_end))
    tx, ty = lens_tangents(camera.lens_mm, 36.0, width, height)
    return bool(np.all(np.abs(project_points(points, placement, tx, ty)) <= 1.0))


def test_views_have_their_own_cameras_and_each_fits_every_ghost(arm: ScenePlan) -> None:
    figure = plan_figure(arm, FigureOptions(ghosts=3, views=("iso", "front", "side", "top")))
    assert [c.name for c in figure.cameras] == ["iso", "front", "side", "top"]
    assert [c.orthographic for c in figure.cameras] == [False, True, True, True]
    assert [p.label for p in figure.panels] == ["iso", "front", "side", "top"]
    assert [p.camera for p in figure.panels] == ["iso", "front", "side", "top"]
    assert {g.panels for g in figure.ghosts} == {(0, 1, 2, 3)}
    backs = np.array([c.placement.rotation[:, 2] for c in figure.cameras])
    np.testing.assert_allclose(backs[1:], [[1, 0, 0], [0, -1, 0], [0, 0, 1]], atol=1e-12)
    assert len({tuple(np.round(c.placement.location, 6)) for c in figure.cameras}) == 4
    assert (figure.layout.columns, figure.layout.rows) == (2, 2)
    origins = np.concatenate([g.T_world_link[:, :3, 3] for g in figure.ghosts])
    trail = next(t for t in arm.displays if t.kind == TRAIL_KIND)
    points = np.concatenate([origins, np.asarray(trail.geometry.points, np.float64)])
    for camera in figure.cameras:
        assert inside(camera, points), camera.name
    framed = figure_points(arm, figure.ghosts)  # link box corners, origins and the trail
    for camera in figure.cameras[1:]:  # orthographic: the tightest side keeps the margin, centred
        local = (framed - camera.placement.location) @ camera.placement.rotation
        width, height = camera.resolution
        half = 0.5 * camera.placement.ortho_scale * np.array([1.0, height / width])
        low, high = local[:, :2].min(axis=0), local[:, :2].max(axis=0)
        np.testing.assert_allclose(low + high, 0.0, atol=1e-9)
        assert np.max(high / half) == pytest.approx(1 - 2 * FRAME_MARGIN)
    one = plan_figure(arm, FigureOptions(at_s=(1.0,), views=("top",)))
    assert [g.time_s for g in one.ghosts] == [pytest.approx(1.0)] and one.cameras[0].orthographic
    with pytest.raises(OptionError, match="--views back: unknown view; choose from iso, front, side, top"):
        plan_figure(arm, FigureOptions(views=("iso", "back")))
    with pytest.raises(OptionError, match="--strip and --views"):
        plan_figure(arm, FigureOptions(strip_s=(1.0,), views=("iso",)))


def test_the_figure_trail_is_a_fixed_arms_tool_and_a_mobile_robots_base(arm: ScenePlan, mobile: ScenePlan) -> None:
    assert tool_link(arm.replay.robots[0]) == "tool"
    assert [trail_frame(t) for t in arm.displays if t.kind == TRAIL_KIND] == ["tool"]
    figure = plan_figure(arm, FigureOptions())
    assert figure.trails == ("tool",) and "trail of the tool link tool of arm" in figure.notes[0]
    assert [trail_frame(t) for t in mobile.displays if t.kind == TRAIL_KIND] == ["base_link"]
    assert figure_trail_frames(mobile.replay, [], None) == ["base_link"]
    assert "trail of the base base_link" in plan_figure(mobile, FigureOptions()).notes[0]
    assert len(plan_figure(arm, FigureOptions(trails=("tool",))).notes) == 0  # asked for: nothing to say


def test_odometry_arrows_along_a_drawn_trail_are_left_out_unless_the_displays_were_chosen(arm: ScenePlan) -> None:
    import dataclasses

    from apollo_blender_core.planning.displays.model import DisplayCounts, DisplayTrack
    from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE

    odometry = DisplayTrack("/odom", ODOMETRY_TYPE, "arrows", None, DisplayCounts())
    poses = DisplayTrack("/goal", "geometry_msgs/msg/PoseStamped", "arrows", None, DisplayCounts())
    with_odometry = dataclasses.replace(arm, displays=[odometry, poses, *arm.displays])
    figure = plan_figure(with_odometry, FigureOptions())
    assert figure.trails == ("tool",) and figure.hidden_displays == ("/odom",)
    assert any("odometry arrows of /odom are left out" in note for note in figure.notes)
    untrailed = dataclasses.replace(arm, displays=[odometry, poses])  # no trail: nothing draws the path
    assert plan_figure(untrailed, FigureOptions()).hidden_displays == ()
    chosen = dataclasses.replace(with_odometry, display_topics=("/odom",))
    assert plan_figure(chosen, FigureOptions()).hidden_displays == ()


def test_a_still_arm_gets_no_tool_trail(tmp_path: Path) -> None:
    path = tmp_path / "still.mcap"
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, cdr(T["std_msgs/msg/String"](data=ARM), "std_msgs/msg/String"), T0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(5):
            writer.write(js, joint_state(T0 + k * S // 10, ["shoulder"], [0.2]), T0 + k * S // 10)
    plan = plan_scene(path, cache_dir=tmp_path / "cache", default_trails="figure")
    assert [t for t in plan.displays if t.kind == TRAIL_KIND] == []
    # nothing travels: of the leaves with three moving joints the first in URDF order
    assert plan_figure(plan, FigureOptions()).notes == ("no trail: the tool link finger of arm moves less than 1 cm "
                                                        "over the span (--trail LINK draws one)",)


def test_the_legend_has_the_trails_time_the_gradient_and_the_displays_bars(arm: ScenePlan, mobile: ScenePlan
                                                                           ) -> None:
    figure = plan_figure(arm, FigureOptions(ghosts=3, gradient=("#ff0000", "#0000ff")))
    trail, ghosts = figure.legend
    assert (trail.title, trail.low, trail.high) == ("trail time, s", 0.0, pytest.approx(SECONDS))
    np.testing.assert_allclose(trail.colors[[0, -1], :3], color_map_linear("turbo", [0.0, 1.0]), atol=1e-6)
    assert (ghosts.title, ghosts.low, ghosts.high) == ("ghost time, s", 0.0, pytest.approx(SECONDS))
    np.testing.assert_allclose(ghosts.colors[[0, -1]], [[1, 0, 0, 1], [0, 0, 1, 1]], atol=1e-6)
    assert figure.layout.legend_rows == 2
    assert plan_figure(arm, FigureOptions(legend=False)).legend == ()
    shown = plan_figure(mobile, FigureOptions())
    entries = legend_entries(mobile.displays)
    assert entries and [bar.title for bar in shown.legend[2:]] == [e.title(len(entries) > 1) for e in entries]
    cloud = shown.legend[2]
    assert (cloud.low, cloud.high) == (entries[0].scale.low, entries[0].scale.high)
    np.testing.assert_allclose(cloud.colors[-1, :3], color_map_linear(entries[0].scale.color_map, [1.0])[0])


def test_bad_options_are_refused_clearly(arm: ScenePlan, tmp_path: Path) -> None:
    with pytest.raises(OptionError, match="--ghosts must be at least 1"):
        plan_figure(arm, FigureOptions(ghosts=0))
    with pytest.raises(OptionError, match="--strip gives the instants itself"):
        plan_figure(arm, FigureOptions(strip_s=(1.0,), at_s=(1.0,)))
    with pytest.raises(OptionError, match="--labels gives 2 captions for 1 panel;"):
        plan_figure(arm, FigureOptions(labels=("a", "b")))
    with pytest.raises(OptionError, match="--gradient: colour 'blue'"):
        plan_figure(arm, FigureOptions(gradient=("blue", "#fff")))



def test_a_log_without_a_robot_makes_panels_of_its_displays_and_trail(tmp_path: Path) -> None:
    plan = plan_scene(write_drive(tmp_path / "drive.mcap"), cache_dir=tmp_path / "cache", still=True,
                      default_trails="figure")
    figure = plan_figure(plan, FigureOptions(strip_s=(0.0, 2.0, 4.0)))
    assert figure.ghosts == () and figure.trails == ("base_link",) and len(figure.panels) == 3
    assert "replays no robot" in figure.notes[-1] and [b.title for b in figure.legend] == ["time, s", "range, m"]
    framing = plan.framing
    assert framing is not None and inside(figure.cameras[0], framing.points)  # the scans as well as the trail
    with pytest.raises(FigureError, match="nothing to frame"):
        plan_figure(plan_scene(tmp_path / "drive.mcap", cache_dir=tmp_path / "cache", camera="none", look="none",
                               trails=[]), FigureOptions())


def test_the_demo_ur5es_default_figure_has_its_tool_trail_and_exact_ghosts(tmp_path: Path) -> None:
    demo = pytest.importorskip("apollo_blender_ros.demo.demo_robot")
    try:
        description = demo.demo_robot_description()
    except URDFError as error:  # airo-models (the demo robot's package) is not installed here
        pytest.skip(str(error))
    path = tmp_path / "ur5e.mcap"
    seconds = np.linspace(0.0, 4.0, 81)
    positions = demo.demo_joint_positions(seconds)
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, cdr(T["std_msgs/msg/String"](data=description), "std_msgs/msg/String"), T0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for t, q in zip(seconds, positions, strict=True):
            ns = T0 + round(t * S)
            writer.write(js, joint_state(ns, list(demo.DEMO_JOINT_NAMES), list(q)), ns)
    plan = plan_scene(path, cache_dir=tmp_path / "cache", still=True, default_trails="figure")
    figure = plan_figure(plan, FigureOptions())
    assert figure.trails == ("tool0",) and "trail of the tool link tool0" in figure.notes[0]
    assert [g.time_s for g in figure.ghosts] == pytest.approx([0.0, 0.8, 1.6, 2.4, 3.2, 4.0])
    robot = load_robot(description)
    for ghost in figure.ghosts:  # the session's joint values at a sample time: no interpolation in between
        q = robot.zero_configuration()
        sample = int(np.argmin(np.abs(seconds - ghost.time_s)))
        for name, value in zip(demo.DEMO_JOINT_NAMES, positions[sample], strict=True):
            q[robot.dof_index(name)] = value
        expected = robot.fk(q)[[robot.link_index(link) for link in ghost.links]]
        np.testing.assert_allclose(ghost.T_world_link, expected, atol=1e-6)
    assert figure.ghosts[-1].links == robot.link_names and figure.ghosts[0].alpha == 1.0
