"""`apollo-blender replay` and `addon`: argument checks (pure), a crafted session end to end, bad input as errors."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.ros_messages import S, T, cdr, header, point

from apollo_blender_core.cli import main
from apollo_blender_core.cli.replay import (
    add_display_arguments,
    display_choice,
    parse_frames,
)
from apollo_blender_core.errors import OptionError, ReplayError
from apollo_blender_core.model.urdf import parse_package_paths
from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.quality import parse_resolution
from apollo_blender_core.session import SessionWriter

T0 = 1_700_000_000 * S

ARM_URDF = """<robot name="tiny">
  <link name="base_link"><visual><geometry><mesh filename="package://tiny_description/meshes/box.stl"/></geometry>
    </visual></link>
  <link name="upper"><visual><origin xyz="0 0 0.25"/><geometry><box size="0.05 0.05 0.5"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""








def _marker(ns_time: int, ns: str, marker_id: int, marker_type: int, frame: str, *, points: list[Any] | None = None,
            frame_locked: bool = False, action: int = 0, scale: float = 0.1) -> Any:
    return T["visualization_msgs/msg/Marker"](
        header=header(ns_time, frame), ns=ns, id=marker_id, type=marker_type, action=action,
        pose=T["geometry_msgs/msg/Pose"](position=point(0, 0, 0.5),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=T["geometry_msgs/msg/Vector3"](x=scale, y=scale, z=scale),
        color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.5, b=0.0, a=1.0),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=frame_locked,
        points=points or [], colors=[], texture_resource="", texture=T["sensor_msgs/msg/CompressedImage"](
            header=header(0), format="", data=np.zeros(0, np.uint8)), uv_coordinates=[], text="",
        mesh_resource="", mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False)


def write_session(path: Path, *, description: str | None = ARM_URDF, joint_names: tuple[str, ...] = ("shoulder",),
                  positions: Any = None, seconds: float = 2.0, more_descriptions: tuple[str, ...] = ()) -> Path:
    """A session as our recorder writes it: description + mesh asset, 50 Hz joint states, /tf, 10 Hz markers."""
    import trimesh

    with SessionWriter(path) as writer:
        if description is not None:
            rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
            writer.write(rd, cdr(T["std_msgs/msg/String"](data=description), "std_msgs/msg/String"), T0)
            for i, other in enumerate(more_descriptions):
                other_id = writer.add_topic(f"/robot{i + 2}/robot_description", "std_msgs/msg/String",
                                            qos={"durability": "transient_local"})
                writer.write(other_id, cdr(T["std_msgs/msg/String"](data=other), "std_msgs/msg/String"), T0)
            stl = trimesh.creation.box(extents=(0.2, 0.2, 0.1)).export(file_type="stl")
            writer.add_asset("package://tiny_description/meshes/box.stl", bytes(stl))
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        tf = writer.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        mk = writer.add_topic("/markers", "visualization_msgs/msg/MarkerArray")
        steps = int(seconds * 50) + 1
        for k in range(steps):
            t = T0 + k * S // 50
            q = [k / 50.0] if positions is None else list(positions[k])
            msg = T["sensor_msgs/msg/JointState"](header=header(t), name=list(joint_names),
                                                  position=np.array(q, dtype=np.float64), velocity=np.zeros(0),
                                                  effort=np.zeros(0))
            writer.write(js, cdr(msg, "sensor_msgs/msg/JointState"), t)
            transform = T["geometry_msgs/msg/TransformStamped"](
                header=header(t, "odom"), child_frame_id="base_link",
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=0.5 * k / 50.0, y=0.0, z=0.0),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
            writer.write(tf, cdr(T["tf2_msgs/msg/TFMessage"](transforms=[transform]), "tf2_msgs/msg/TFMessage"), t)
            if k % 5 == 0:
                path_points = [point(i * 0.1, 0.1 * k / 50.0, 0) for i in range(k // 5 + 2)]
                array = T["visualization_msgs/msg/MarkerArray"](markers=[
                    _marker(t, "path", 0, 4, "odom", points=path_points, scale=0.02),
                    _marker(t, "tool", 1, 1, "base_link", frame_locked=True)])
                writer.write(mk, cdr(array, "visualization_msgs/msg/MarkerArray"), t)
    return path


# -- argument parsing (pure) ---------------------------------------------------------------------------------------


def test_frame_ranges_resolution_and_package_paths() -> None:
    assert parse_frames("-1:-1", 1, 100) == (100, 100)
    assert parse_frames("10:20", 1, 100) == (10, 20)
    assert parse_frames(":50", 1, 100) == (1, 50)
    assert parse_frames("90:500", 1, 100) == (90, 100)
    assert parse_frames(None, 1, 100) is None
    for bad, message in [("5:2", "before it starts"), ("a:b", "integers"), ("1:2:3", "A:B")]:
        with pytest.raises(OptionError, match=message):
            parse_frames(bad, 1, 100)
    with pytest.raises(ReplayError, match="outside"):
        parse_frames("200:300", 1, 100)
    assert parse_resolution("640x480") == (640, 480)
    with pytest.raises(OptionError, match="WIDTHxHEIGHT"):
        parse_resolution("640")
    assert parse_package_paths(["a=/", "b=~"]) == {"a": Path("/"), "b": Path.home().resolve()}
    with pytest.raises(OptionError, match="PKG=DIR"):
        parse_package_paths(["nodir"])


def test_help_lists_the_options(capsys: Any) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["replay", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for option in ("--render", "--engine", "--frames", "--fixed-frame", "--urdd", "--package-path", "--hulls",
                   "--speed", "--camera", "--look"):
        assert option in out
    with pytest.raises(SystemExit):
        main(["addon", "build", "--help"])


def test_user_mistakes_are_errors_not_tracebacks(tmp_path: Path, capsys: Any) -> None:
    assert main(["replay", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "x.blend")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["replay", str(tmp_path)]) == 1
    assert "nothing to write" in capsys.readouterr().err
    assert main(["replay", str(tmp_path), "-o", str(tmp_path / "x.txt")]) == 1
    assert ".blend" in capsys.readouterr().err
    assert main(["replay", str(tmp_path), "--render", str(tmp_path / "x.gif")]) == 1
    assert ".png or .mp4" in capsys.readouterr().err
    assert main(["replay", str(tmp_path), "-o", str(tmp_path / "x.blend"), "--speed", "0"]) == 1
    assert "speed" in capsys.readouterr().err
    assert main(["replay", str(tmp_path), "-o", str(tmp_path / "x.blend"), "--point-size", "3 furlongs"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: --point-size '3 furlongs': unknown unit 'furlongs'") and "Traceback" not in err
    assert main(["replay", str(tmp_path), "-o", str(tmp_path / "x.blend"), "--point-size=-2px"]) == 1
    assert "positive" in capsys.readouterr().err


def test_point_sizes_take_pixels_or_metres_and_a_bare_number_keeps_metres() -> None:
    def options(*extra: str) -> DisplayOptions:
        parser = argparse.ArgumentParser()
        add_display_arguments(parser)
        return display_choice(parser.parse_args(list(extra)))[0]

    assert (options().point_size_px, options().point_size_m) == (3.0, None)  # pixels of the picture by default
    assert (options("--point-size", "5px").point_size_px, options("--point-size", "5px").point_size_m) == (5.0, None)
    assert options("--point-size", "0.02m").point_size_m == 0.02
    assert options("--point-size", "0.02").point_size_m == 0.02  # as before: metres
    assert (options().line_width_px, options().line_width_m, options().arrow_length_px) == (4.0, None, 60.0)
    assert options("--line-width", "0.05m").line_width_m == 0.05
    assert options("--arrow-size", "0.65m").arrow_length_m == pytest.approx(0.65)
    assert options("--arrow-size", "40px").arrow_length_px == 40.0
    with pytest.raises(ReplayError, match="--line-width '2 cubits': unknown unit"):
        options("--line-width", "2 cubits")


# -- end to end (bpy) ----------------------------------------------------------------------------------------------


def test_recorded_session_round_trips_into_a_blend(tmp_path: Path, capsys: Any, monkeypatch: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    from apollo_blender_core.urdd.robots import load_robot

    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap")
    out = tmp_path / "scene.blend"
    assert main(["replay", str(session), "-o", str(out), "--fps", "25", "--quiet"]) == 0
    summary = capsys.readouterr().out
    assert "robot 'tiny'" in summary and "base from TF" in summary and "2 identities" in summary
    assert "wrote" in summary and out.is_file()

    bpy.ops.wm.open_mainfile(filepath=str(out))
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end, scene.render.fps) == (1, 51, 25)
    robot = load_robot(ARM_URDF)
    upper = next(o for o in bpy.data.objects if o.get("apollo_link") == "upper" or o.name.endswith(":upper"))
    base = next(o for o in bpy.data.objects if o.get("apollo_link") == "base_link" or o.name.endswith(":base_link"))
    meshes = [o for o in base.children_recursive if o.type == "MESH"]
    assert meshes, "the attached STL became the base link's mesh"
    for frame in (1, 13, 40, 51):
        scene.frame_set(frame)
        t = (frame - 1) / 25.0
        T_odom_base = np.eye(4)
        T_odom_base[0, 3] = 0.5 * t
        expected = T_odom_base @ robot.fk(np.array([t]))[robot.link_index("upper")]
        np.testing.assert_allclose(np.array(upper.matrix_world), expected, atol=1e-5)
    path = bpy.data.collections["markers/path/0"].objects[0]
    tool = bpy.data.collections["markers/tool/1"].objects[0]
    scene.frame_set(26)  # t = 1 s: the tool cube rides on base_link (frame_locked), 0.5 m above it
    np.testing.assert_allclose(np.array(tool.matrix_world.translation), [0.5, 0, 0.5], atol=1e-6)
    assert not path.hide_render
    assert float(scene["apollo_stamp_s"]) == pytest.approx(1.0)


def test_second_replay_reuses_the_cached_urdd(tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap", seconds=0.2)
    assert main(["replay", str(session), "-o", str(tmp_path / "a.blend"), "--quiet"]) == 0
    first = capsys.readouterr().out
    match = re.search(r"URDD (\S+)\)", first)
    assert match, first
    folder = Path(match.group(1))
    assert (folder / "urdf_module" / "module.json").is_file()
    stamps = {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}
    assert main(["replay", str(session), "-o", str(tmp_path / "b.blend"), "--quiet"]) == 0
    assert f"URDD {folder})" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()} == stamps  # not rebuilt


def test_render_still_without_keeping_a_blend(tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap", seconds=0.5)
    png = tmp_path / "still.png"
    code = main(["replay", str(session), "--render", str(png), "--resolution", "64x48", "--frames", "-1:-1",
                 "--engine", "workbench", "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert png.is_file() and png.stat().st_size > 0
    assert not list(tmp_path.glob("*.blend"))


def test_bad_sessions_replay_what_they_can(tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    positions = np.zeros((26, 1))
    positions[5] = np.nan
    positions[6] = np.inf
    nan_session = write_session(tmp_path / "nan.mcap", positions=positions, seconds=0.5)
    assert main(["replay", str(nan_session), "-o", str(tmp_path / "a.blend"), "--quiet"]) == 0
    assert "non-finite joint positions" in capsys.readouterr().out
    strangers = write_session(tmp_path / "names.mcap", joint_names=("elbow_of_someone_else",), seconds=0.5)
    assert main(["replay", str(strangers), "-o", str(tmp_path / "b.blend"), "--quiet"]) == 0
    assert "match no joint of robot 'tiny'" in capsys.readouterr().out
    not_urdf = write_session(tmp_path / "sdf.mcap", description="<sdf version='1.6'><model name='m'/></sdf>",
                             seconds=0.5)
    assert main(["replay", str(not_urdf), "-o", str(tmp_path / "c.blend"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "is not a usable URDF" in out and "markers: " in out


def test_corrupt_bag_is_one_error_line(tmp_path: Path) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    run = subprocess.run([sys.executable, "-m", "apollo_blender_core.cli", "replay", str(broken), "-o",
                          str(tmp_path / "x.blend"), "--quiet"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines()[-1].startswith("error:")
    assert "Traceback" not in run.stderr


def test_several_robot_descriptions_give_one_collection_each(tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    second = ARM_URDF.replace('name="tiny"', 'name="tiny2"').replace('"shoulder"', '"shoulder2"')
    session = write_session(tmp_path / "two.mcap", seconds=0.5, joint_names=("shoulder", "shoulder2"),
                            positions=np.stack([np.linspace(0, 1, 26), -np.linspace(0, 1, 26)], axis=1),
                            more_descriptions=(second,))
    out = tmp_path / "two.blend"
    assert main(["replay", str(session), "-o", str(out), "--quiet"]) == 0
    summary = capsys.readouterr().out
    assert "robot 'tiny'" in summary and "robot 'tiny2'" in summary
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert {c.name for c in bpy.data.collections if c.name.startswith("robot/")} == {"robot/tiny", "robot/tiny2"}


def test_a_frame_range_renders_a_png_sequence(tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap", seconds=0.2)
    code = main(["replay", str(session), "--render", str(tmp_path / "shot.png"), "--frames", "2:3", "--resolution",
                 "32x24", "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.glob("shot_*.png")) == ["shot_0002.png", "shot_0003.png"]


def test_planned_camera_sees_every_object_on_every_frame(tmp_path: Path, monkeypatch: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    from dataclasses import replace

    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.blender.scene import world_bounding_points
    from apollo_blender_core.planning.scene_geometry import CameraPlacement, lens_tangents, project_points
    from apollo_blender_core.planning.scene_plan import plan_scene

    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    plan = plan_scene(write_session(tmp_path / "run.mcap"))
    result = apply_scene_plan(plan)
    assert [t.topic for t in plan.displays] == ["trail/base_link"]  # the mobile base's path, by default
    assert list(result.timings_s) == ["read", "robot", "plan", "scene", "display objects", "camera"]
    scene, camera = result.scene, result.scene.camera
    # what Blender shows, evaluated on every frame: the planned framing (boxes on sampled frames) encloses it
    corners = world_bounding_points(result.built.collection, range(scene.frame_start, scene.frame_end + 1), scene)
    M = np.array(camera.matrix_world)  # evaluated by the frame changes above
    seen_from = CameraPlacement(M[:3, 3], M[:3, :3], np.zeros(4), 0.0, 0.0, 0.0, 0.0)
    tx, ty = lens_tangents(camera.data.lens, camera.data.sensor_width, scene.render.resolution_x,
                           scene.render.resolution_y)
    image = np.abs(project_points(corners, seen_from, tx, ty))
    assert image.max() <= 1.0 and image.max() > 0.7  # all in the picture, and not lost in the middle of it
    assert plan.ground_z == 0.0  # where RViz draws its grid: z = 0 of the fixed frame, not the lowest vertex
    assert bpy.data.objects["apollo_ground"].location.z == pytest.approx(0.0, abs=1e-9)
    assert len([o for o in scene.objects if o.type == "LIGHT"]) == 3  # the studio rig
    with pytest.raises(ReplayError, match="no camera object"):
        apply_scene_plan(replace(plan, camera="nowhere"))


def test_the_blend_saved_beside_a_render_keeps_the_render_settings(tmp_path: Path, monkeypatch: Any) -> None:
    bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")
    from apollo_blender_core.blender.render import probe_engine
    from apollo_blender_core.errors import RenderError

    try:
        probe_engine("WORKBENCH")
    except RenderError as exc:
        pytest.skip(f"Workbench cannot render on this machine: {exc}")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap", seconds=0.2)
    blend, still = tmp_path / "scene.blend", tmp_path / "shot.png"
    assert main(["replay", str(session), "-o", str(blend), "--render", str(still), "--quality", "draft",
                 "--resolution", "64x48", "--quiet"]) == 0
    assert still.is_file()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    # draft: Workbench, one FXAA pass, no cast shadows, at the asked resolution (not Blender's EEVEE 1920x1080)
    assert scene.render.engine == "BLENDER_WORKBENCH"
    assert (scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage) == (64, 48, 100)
    assert scene.display.render_aa == "FXAA"
    assert not scene.display.shading.show_shadows
    # without --render the .blend keeps the settings of --quality (default preview: Workbench 960x540)
    assert main(["replay", str(session), "-o", str(blend), "--quiet"]) == 0
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    render = bpy.context.scene.render
    assert (render.engine, render.resolution_x, render.resolution_y) == ("BLENDER_WORKBENCH", 960, 540)


def test_replay_json_is_one_summary_on_stdout(tmp_path: Path, capsys: Any, monkeypatch: Any) -> None:
    pytest.importorskip("bpy", reason="needs Blender's bpy module")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path / "cache"))
    session = write_session(tmp_path / "run.mcap", seconds=0.2)
    out = tmp_path / "a.blend"
    assert main(["replay", str(session), "-o", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)  # nothing else on stdout
    assert data["scene"] == str(out) and data["robots"] == ["tiny"] and data["rendered"] == []
    assert data["frames"][0] == 1 and any("robot 'tiny'" in line for line in data["summary"])
