"""Figures applied in Blender (real bpy): ghosts are static copies at the robot's forward kinematics that share its
meshes, trails lie on the planned path, strip panels share one camera, each panel shows only its own ghosts, the
animated robot never renders, and a saved ``.blend`` alone renders every panel."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.display_session import write_robot_session  # noqa: E402
from support.figure_plans import frame_times_s, ghost_figure, link_poses, strip_figure, views_figure  # noqa: E402

from apollo_blender_core.blender.figure import (  # noqa: E402
    COVERED_PROPERTY,
    INSET_MODIFIER,
    PANELS_PROPERTY,
    TIME_PROPERTY,
    apply_figure_plan,
    panel_specs,
    render_panel,
    render_panels,
    show_panel,
)
from apollo_blender_core.blender.geometry_nodes import TUBE_SECTIONS  # noqa: E402
from apollo_blender_core.blender.render import configure_render  # noqa: E402
from apollo_blender_core.blender.replay_scene import apply_scene_plan  # noqa: E402
from apollo_blender_core.blender.robot_objects import LINK_PROPERTY, ROBOT_PROPERTY  # noqa: E402
from apollo_blender_core.blender.scene import rendered_objects, save_blend  # noqa: E402
from apollo_blender_core.errors import RenderError, ReplayError  # noqa: E402
from apollo_blender_core.planning.figure.model import FigureOptions  # noqa: E402
from apollo_blender_core.planning.figure.overlap import INSET_M  # noqa: E402
from apollo_blender_core.planning.figure.plan import plan_figure  # noqa: E402
from apollo_blender_core.planning.replay_plan import ReplayOptions  # noqa: E402
from apollo_blender_core.planning.scene_plan import plan_scene  # noqa: E402
from apollo_blender_core.planning.trails import TRAIL_KIND, trail_frame  # noqa: E402

PANEL_PX = (64, 48)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny robot: ``base_link`` slides 1 m along x of ``odom`` in 2 s while ``shoulder`` turns ``upper``."""
    return write_robot_session(tmp_path_factory.mktemp("figure") / "tiny.apollo", {}, [])


@pytest.fixture(scope="module")
def mobile(session: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Its scene plan in ``odom`` (the base moves), with trails of the base and of the link ``upper``."""
    return plan_scene(session, cache_dir=tmp_path_factory.mktemp("cache"), still=True, resolution=PANEL_PX,
                      trails=["base_link", "upper"])


@pytest.fixture(scope="module")
def fixed(session: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Its scene plan in ``base_link`` (a fixed arm: the base link stands still)."""
    return plan_scene(session, ReplayOptions(fixed_frame="base_link"), cache_dir=tmp_path_factory.mktemp("cache"),
                      still=True, resolution=PANEL_PX, trails=["upper"])


def ghost_objects(collection: Any) -> list[Any]:
    return [obj for obj in collection.objects if obj.type == "MESH"]


def world(obj: Any) -> np.ndarray:
    return np.array(obj.matrix_world, dtype=np.float64)


def six(scene_plan: Any) -> list[int]:
    return [round(float(i)) for i in np.linspace(0, scene_plan.replay.num_frames - 1, 6)]


def test_ghosts_are_the_robots_fk_share_its_meshes_and_survive_a_reload(mobile: Any, tmp_path: Path) -> None:
    indices = six(mobile)
    plan = ghost_figure(mobile, indices, trails=("base_link",))
    result = apply_scene_plan(mobile)
    robot = result.built.robots[0]
    robot_meshes = {str(o[LINK_PROPERTY]): o.data.name for o in robot.collection.all_objects if o.type == "MESH"}
    figure = apply_figure_plan(result, plan)
    names = list(mobile.replay.robots[0].robot.link_names)
    times = frame_times_s(mobile)

    def check() -> None:
        collections = [bpy.data.collections[f"figure/ghost/{k}"] for k in range(len(indices))]
        for k, (collection, index) in enumerate(zip(collections, indices, strict=True)):
            objects = ghost_objects(collection)
            assert sorted(str(o[LINK_PROPERTY]) for o in objects) == sorted(robot_meshes)  # one mesh per link
            poses = link_poses(mobile, 0, index)
            for obj in objects:
                link = str(obj[LINK_PROPERTY])
                np.testing.assert_allclose(world(obj), poses[names.index(link)], atol=1e-6)
                assert obj.data.name == robot_meshes[link]  # the robot's own mesh datablock, not a copy
                assert obj[ROBOT_PROPERTY] == "tiny"
                assert obj[TIME_PROPERTY] == pytest.approx(times[index], abs=1e-9)
                assert obj.parent is None and COVERED_PROPERTY not in obj  # the base moves: nothing is covered
            if k:  # the gradient: every ghost its own colour, each solid (alpha 1)
                assert not np.allclose(objects[0].color, ghost_objects(collections[k - 1])[0].color)
            assert all(o.color[3] == pytest.approx(1.0) for o in objects)

    check()
    # earlier ghosts sit a hair inside later ones (no z-fighting where a surface stays put): the first is inset by
    # one step per later ghost along its normals, the last keeps the exact geometry
    first, last = ghost_objects(figure.ghost_collections[0])[0], ghost_objects(figure.ghost_collections[-1])[0]
    assert last.modifiers.get(INSET_MODIFIER) is None
    assert last.display.show_shadows and not first.display.show_shadows  # Workbench: the latest casts the shadow
    assert first.modifiers[INSET_MODIFIER].strength == pytest.approx(-(len(indices) - 1) * INSET_M)
    moved = np.linalg.norm(local_vertices(first, evaluated=True) - local_vertices(first, evaluated=False), axis=1)
    np.testing.assert_allclose(moved, (len(indices) - 1) * INSET_M, atol=2e-7)
    assert len(bpy.data.meshes) == len({m.name for m in bpy.data.meshes})
    assert sum(1 for m in bpy.data.meshes if m.name in robot_meshes.values()) == len(robot_meshes)
    assert len(figure.ghost_collections) == len(indices) and not figure.problems
    path = save_blend(tmp_path / "figure.blend")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    check()
    assert [s.ghosts for s in panel_specs(bpy.context.scene)] == [tuple(f"figure/ghost/{k}" for k in range(6))]


def local_vertices(obj: Any, *, evaluated: bool) -> np.ndarray:
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data if evaluated else obj.data
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def test_the_animated_robot_is_hidden_and_does_not_render(mobile: Any, tmp_path: Path) -> None:
    result = apply_scene_plan(mobile)
    apply_figure_plan(result, ghost_figure(mobile, six(mobile)))
    scene = result.scene
    robot = result.built.robots[0]
    shown = {o.name for o in rendered_objects(scene)}
    robot_meshes = [o for o in robot.collection.all_objects if o.type == "MESH"]
    assert robot_meshes and not shown & {o.name for o in robot_meshes}
    assert all(c.hide_render and c.hide_viewport for c in result.built.robot_collections)
    (with_robot,) = render_panels(scene, tmp_path / "a", quality="draft")
    for obj in robot_meshes:
        bpy.data.objects.remove(obj, do_unlink=True)
    (without_robot,) = render_panels(scene, tmp_path / "b", quality="draft")
    assert np.array_equal(png(with_robot), png(without_robot))  # the hidden robot adds no pixel
    assert png(with_robot).std() > 0  # and the picture is not blank: the ghosts show


def png(path: Path) -> np.ndarray:
    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        pixels = np.empty(image.size[0] * image.size[1] * image.channels, np.float32)
        image.pixels.foreach_get(pixels)
        return pixels.reshape(image.size[1], image.size[0], image.channels)
    finally:
        bpy.data.images.remove(image)


def test_a_link_that_stands_still_is_drawn_once_in_the_latest_colour(fixed: Any) -> None:
    indices = [0, fixed.replay.num_frames // 2, fixed.replay.num_frames - 1]
    result = apply_scene_plan(fixed)
    figure = apply_figure_plan(result, ghost_figure(fixed, indices))
    for k, collection in enumerate(figure.ghost_collections):
        by_link = {str(o[LINK_PROPERTY]): o for o in ghost_objects(collection)}
        last = k == len(indices) - 1
        # the base does not move in base_link: only the last ghost shows it; the arm moves, so every ghost shows it
        assert by_link["base_link"].hide_render is not last and (COVERED_PROPERTY in by_link["base_link"]) is not last
        assert not by_link["upper"].hide_render
    shown = [o for o in rendered_objects(result.scene) if LINK_PROPERTY in o]
    assert sorted(str(o[LINK_PROPERTY]) for o in shown) == ["base_link"] + ["upper"] * len(indices)


def evaluated_ring_centres(obj: Any) -> np.ndarray:
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    M = world(obj)
    points = co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    return points.reshape(-1, TUBE_SECTIONS, 3).mean(axis=1)


def test_trails_are_marked_lie_on_the_links_path_and_undrawn_trails_hide(mobile: Any) -> None:
    result = apply_scene_plan(mobile)
    figure = apply_figure_plan(result, ghost_figure(mobile, six(mobile), trails=("upper",)))
    (obj,) = figure.trail_objects["upper"]
    assert obj["apollo_trail"] == "upper"
    assert result.built.display_collections["trail/base_link"].hide_render  # planned, but not in this figure
    assert not result.built.display_collections["trail/upper"].hide_render
    (track,) = [t for t in mobile.displays if t.kind == TRAIL_KIND and trail_frame(t) == "upper"]
    planned = np.asarray(track.geometry.points, np.float64).reshape(-1, 3)
    centres = evaluated_ring_centres(obj)  # the panel's frame is the last: the whole trail shows
    assert centres.shape[0] == planned.shape[0]
    assert np.linalg.norm(centres[:, None] - planned[None], axis=2).min(axis=1).max() < 1e-6
    # and the planned points are the link's forward kinematics on replay frames
    names = list(mobile.replay.robots[0].robot.link_names)
    fk = np.array([link_poses(mobile, 0, k)[names.index("upper"), :3, 3] for k in range(mobile.replay.num_frames)])
    assert np.linalg.norm(planned[:, None] - fk[None], axis=2).min(axis=1).max() < 1e-6


def test_strip_panels_share_one_camera_and_show_only_their_own_ghost(mobile: Any, tmp_path: Path) -> None:
    indices = [0, 20, 40, 60]
    plan = strip_figure(mobile, indices)
    result = apply_scene_plan(mobile)
    figure = apply_figure_plan(result, plan)
    scene = result.scene
    stored = json.loads(scene[PANELS_PROPERTY])
    assert [p["frame"] for p in stored] == [g.frame for g in plan.ghosts]
    assert [p["label"] for p in stored] == [p.label for p in plan.panels]
    cameras, matrices = [], []
    for n, ghost in enumerate(plan.ghosts):
        spec = show_panel(scene, n)
        assert scene.frame_current == ghost.frame == spec.frame
        assert (scene.render.resolution_x, scene.render.resolution_y) == PANEL_PX
        cameras.append(scene.camera.name)
        matrices.append(world(scene.camera))
        hidden = [c.hide_render for c in figure.ghost_collections]
        assert hidden == [k != n for k in range(len(indices))]
        assert [c.hide_viewport for c in figure.ghost_collections] == hidden
        times = {float(o[TIME_PROPERTY]) for o in rendered_objects(scene) if TIME_PROPERTY in o}
        assert times == {ghost.time_s}
    assert cameras == ["figure/camera/figure"] * len(indices)
    np.testing.assert_array_equal(np.array(matrices), np.repeat(matrices[:1], len(indices), axis=0))
    paths = render_panels(scene, tmp_path / "panels", quality="draft")
    assert [p.name for p in paths] == [f"panel_{n:02d}.png" for n in range(len(indices))]
    images = [png(p) for p in paths]
    assert all(i.shape[:2] == (PANEL_PX[1], PANEL_PX[0]) for i in images)
    assert not np.array_equal(images[0], images[-1])  # each panel shows its own instant
    # the saved file alone renders any panel, as a render worker does with it
    blend = save_blend(tmp_path / "strip.blend")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    again = render_panel(bpy.context.scene, 2, tmp_path / "again.png", quality="draft")
    assert np.array_equal(png(again), images[2])


def test_views_have_a_camera_each_perspective_or_orthographic(mobile: Any) -> None:
    plan = views_figure(mobile, 30)
    result = apply_scene_plan(mobile)
    figure = apply_figure_plan(result, plan)
    iso, top = figure.cameras["iso"], figure.cameras["top"]
    assert (iso.name, top.name) == ("figure/camera/iso", "figure/camera/top")
    assert iso.data.type == "PERSP" and iso.data.lens == pytest.approx(plan.cameras[0].lens_mm)
    assert top.data.type == "ORTHO"
    assert top.data.ortho_scale == pytest.approx(plan.cameras[1].placement.ortho_scale, rel=1e-6)
    for obj, camera in ((iso, plan.cameras[0]), (top, plan.cameras[1])):  # placed exactly where planned
        np.testing.assert_allclose(world(obj)[:3, :3], camera.placement.rotation, atol=1e-6)
        np.testing.assert_allclose(world(obj)[:3, 3], camera.placement.location, atol=1e-5)
        assert obj.data.clip_end == pytest.approx(camera.placement.clip_end, rel=1e-6)
    for n, name in enumerate(("figure/camera/iso", "figure/camera/top")):
        assert show_panel(result.scene, n).camera == name and result.scene.camera.name == name
        assert not figure.ghost_collections[0].hide_render


def test_a_fading_ghost_keeps_the_robots_colours_and_is_translucent(mobile: Any) -> None:
    result = apply_scene_plan(mobile)
    robot = result.built.robots[0]
    own = {str(o[LINK_PROPERTY]): tuple(o.color)[:3] for o in robot.collection.all_objects if o.type == "MESH"}
    plan = ghost_figure(mobile, six(mobile), fade=True)
    figure = apply_figure_plan(result, plan)
    alphas = []
    for ghost, collection in zip(plan.ghosts, figure.ghost_collections, strict=True):
        objects = ghost_objects(collection)
        assert all(tuple(o.color)[:3] == pytest.approx(own[str(o[LINK_PROPERTY])]) for o in objects)
        alphas.append(objects[0].color[3])
        assert objects[0].color[3] == pytest.approx(ghost.alpha, abs=1e-6)
    assert alphas[0] < 0.5 and alphas[-1] == 1.0 and alphas == sorted(alphas)
    # Workbench draws the older ghosts opaque, mixed with the white world by their alpha (so the rest keeps its
    # studio light and colours); EEVEE and Cycles get them translucent again
    first = ghost_objects(figure.ghost_collections[0])[0]
    rgb = np.array(own[str(first[LINK_PROPERTY])])
    configure_render(result.scene, engine="WORKBENCH", resolution=PANEL_PX, probe=False)
    np.testing.assert_allclose(first.color, [*(alphas[0] * rgb + (1 - alphas[0])), 1.0], atol=1e-6)
    assert result.scene.display.shading.light == "STUDIO"
    for engine in ("EEVEE", "CYCLES"):
        configure_render(result.scene, engine=engine, resolution=PANEL_PX, probe=False)
        np.testing.assert_allclose(first.color, [*rgb, alphas[0]], atol=1e-6)


def test_bad_figures_and_panels_are_refused_with_a_clear_message(mobile: Any) -> None:
    result = apply_scene_plan(mobile)
    with pytest.raises(RenderError, match="holds no figure"):
        show_panel(result.scene, 0)
    plan = ghost_figure(mobile, [0, 10])
    wrong = type(plan)(plan.kind, plan.ghosts, plan.trails, plan.cameras,
                       (type(plan.panels[0])(10, 0.3, "side"),), plan.layout)
    with pytest.raises(ReplayError, match="camera 'side'"):
        apply_figure_plan(result, wrong)
    result = apply_scene_plan(mobile)
    apply_figure_plan(result, plan)
    with pytest.raises(RenderError, match=r"1 panels; panel 3 is outside 0\.\.0"):
        show_panel(result.scene, 3)


@pytest.fixture(scope="module")
def planned(session: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The scene plan the figure command makes: the figure's default trails."""
    return plan_scene(session, cache_dir=tmp_path_factory.mktemp("cache"), still=True, resolution=PANEL_PX,
                      default_trails="figure")


@pytest.mark.parametrize("options", [FigureOptions(width_in=1.0, dpi=100),
                                     FigureOptions(strip_s=(0.0, 1.0, 2.0), width_in=2.0, dpi=100),
                                     FigureOptions(views=("iso", "top"), at_s=(1.0,), width_in=2.0, dpi=100)],
                         ids=["ghosts", "strip", "views"])
def test_a_planned_figure_applies_poses_cameras_trails_and_panels(planned: Any, options: FigureOptions,
                                                                 tmp_path: Path) -> None:
    plan = plan_figure(planned, options)
    result = apply_scene_plan(planned)
    figure = apply_figure_plan(result, plan)
    assert not figure.problems
    for ghost, collection in zip(plan.ghosts, figure.ghost_collections, strict=True):
        objects = ghost_objects(collection)
        assert objects and all(o[TIME_PROPERTY] == pytest.approx(ghost.time_s) for o in objects)
        for obj in objects:
            np.testing.assert_allclose(world(obj), ghost.T_world_link[ghost.links.index(obj[LINK_PROPERTY])],
                                       atol=1e-6)
    assert sorted(figure.trail_objects) == sorted(plan.trails)
    assert all(o["apollo_trail"] in plan.trails for objects in figure.trail_objects.values() for o in objects)
    for camera in plan.cameras:
        obj = figure.cameras[camera.name]
        assert (obj.data.type == "ORTHO") is camera.orthographic
        np.testing.assert_allclose(world(obj)[:3, 3], camera.placement.location, atol=1e-5)
    cameras = set()
    for index, panel in enumerate(plan.panels):
        spec = show_panel(result.scene, index)
        assert spec.frame == panel.frame == result.scene.frame_current and spec.label == panel.label
        cameras.add(spec.camera)
        shown = {c.name for c in figure.ghost_collections if not c.hide_render}
        assert shown == {c.name for g, c in zip(plan.ghosts, figure.ghost_collections, strict=True)
                         if index in g.panels}
    assert len(cameras) == (len(plan.panels) if plan.kind == "views" else 1)
    paths = render_panels(result.scene, tmp_path, quality="draft")
    assert [png(p).shape[1::-1] for p in paths] == [plan.layout.panel_px] * len(plan.panels)


def test_odometry_along_the_drawn_trail_is_hidden_and_other_displays_show(tmp_path: Path) -> None:
    from support.display_session import DISPLAY_TOPICS, T0, S, display_message

    topics = {topic: (DISPLAY_TOPICS[topic], lambda ns, k, topic=topic: display_message(topic, ns, k))
              for topic in ("/odom", "/goal")}
    path = write_robot_session(tmp_path / "odom.apollo", topics, [T0 + round(t * S) for t in (0.2, 0.7, 1.2)])
    scene_plan = plan_scene(path, cache_dir=tmp_path / "cache", still=True, default_trails="figure")
    plan = plan_figure(scene_plan, FigureOptions(width_in=1.0, dpi=64))
    assert plan.trails == ("base_link",) and plan.hidden_displays == ("/odom",)
    result = apply_scene_plan(scene_plan)
    apply_figure_plan(result, plan)
    collections = result.built.display_collections
    assert collections["/odom"].hide_render and collections["/odom"].hide_viewport
    assert not collections["/goal"].hide_render
    odometry_objects = {obj.name for obj in collections["/odom"].all_objects}
    assert odometry_objects and not odometry_objects & {obj.name for obj in rendered_objects(result.scene)}
