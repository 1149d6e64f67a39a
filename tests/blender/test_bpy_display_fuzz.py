"""Fuzzed display topics (hypothesis, see :mod:`support.display_fuzz`) applied to real bpy with the replay's
camera, lights and ground, and fed in turn to a live display mirror and view (rewritten in place): nothing raises,
and no object, mesh, attribute, curve, camera, light, image, node socket or keyframe of the scene holds a
non-finite value, in its data or evaluated on the first, middle and last frame (the live view: on its current
frame)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from hypothesis import strategies as st  # noqa: E402
from support.display_fuzz import (  # noqa: E402
    FPS,
    REPLAY_S,
    Topic,
    arm_robot,
    corpus_topics,
    display_options,
    each_corpus_case,
    fuzz_each_type,
    fuzzed_topic,
    non_finite,
    plan_topics,
    topics_for,
    valid_topics,
)
from support.display_scenes import T_world  # noqa: E402

from apollo_blender_core.blender.compat import iter_fcurves  # noqa: E402
from apollo_blender_core.blender.displays import apply_displays  # noqa: E402
from apollo_blender_core.blender.live import LiveView  # noqa: E402
from apollo_blender_core.blender.replay_scene import frame_and_light  # noqa: E402
from apollo_blender_core.live.display_mirror import DisplayMirror  # noqa: E402
from apollo_blender_core.live.mirror import LiveFrame  # noqa: E402
from apollo_blender_core.planning.framing import Framing  # noqa: E402

_ATTRIBUTE_WIDTH = {"FLOAT": ("value", 1), "INT": None, "FLOAT_VECTOR": ("vector", 3), "FLOAT2": ("vector", 2),
                    "FLOAT_COLOR": ("color", 4), "QUATERNION": ("value", 4), "FLOAT4X4": ("value", 16)}
_DATA = ("objects", "meshes", "pointclouds", "curves", "hair_curves", "cameras", "lights", "materials", "worlds",
         "node_groups", "images", "actions", "scenes")


def float_properties(struct: Any, where: str) -> list[str]:
    """The FLOAT properties of one bpy struct (scalars and arrays) that are not finite."""
    bad = []
    for prop in struct.bl_rna.properties:
        if prop.type != "FLOAT" or prop.identifier in ("rna_type",):
            continue
        try:
            value = getattr(struct, prop.identifier)
        except (AttributeError, RuntimeError):
            continue
        values = np.asarray(value if prop.is_array else [value], dtype=np.float64)
        if not np.isfinite(values).all():
            bad.append(f"{where}.{prop.identifier} = {values.ravel()[:8].tolist()}")
    return bad


def attribute_values(attributes: Any, where: str) -> list[str]:
    bad = []
    for attribute in attributes:
        spec = _ATTRIBUTE_WIDTH.get(attribute.data_type)
        if spec is None or not len(attribute.data):
            continue
        field, width = spec
        values = np.empty(len(attribute.data) * width, np.float32)
        attribute.data.foreach_get(field, values)
        if not np.isfinite(values).all():
            bad.append(f"{where}.attributes[{attribute.name!r}] ({attribute.data_type}) has "
                       f"{int((~np.isfinite(values)).sum())} non-finite values")
    return bad


def node_tree_values(tree: Any, where: str) -> list[str]:
    bad = []
    for node in tree.nodes:
        for socket in node.inputs:
            if hasattr(socket, "default_value") and not isinstance(socket.default_value, str | bool | int):
                try:
                    values = np.asarray(socket.default_value, dtype=np.float64).ravel()
                except (TypeError, ValueError):
                    continue
                if not np.isfinite(values).all():
                    bad.append(f"{where}.nodes[{node.name!r}].inputs[{socket.name!r}] = {values.tolist()}")
    return bad


def scene_non_finite() -> list[str]:
    """Every non-finite value the scene's data holds (see the module docstring)."""
    bad: list[str] = []
    for kind in _DATA:
        for block in getattr(bpy.data, kind, ()):
            where = f"{kind}[{block.name!r}]"
            bad += float_properties(block, where)
            if kind == "objects":
                bad += [f"{where}.matrix_world" for _ in [0] if not np.isfinite(np.array(block.matrix_world)).all()]
                for modifier in block.modifiers:
                    bad += float_properties(modifier, f"{where}.modifiers[{modifier.name!r}]")
                    for key, value in modifier.items():
                        if isinstance(value, float) and not np.isfinite(value):
                            bad.append(f"{where}.modifiers[{modifier.name!r}][{key!r}] = {value}")
                if block.animation_data is not None:
                    bad += keyframes(block, where)
            elif hasattr(block, "attributes"):
                bad += attribute_values(block.attributes, where)
            if kind == "cameras":
                bad += float_properties(block.dof, f"{where}.dof")
            if kind == "scenes":
                bad += float_properties(block.render, f"{where}.render")
            if kind == "images" and block.size[0] * block.size[1]:
                pixels = np.empty(len(block.pixels), np.float32)
                block.pixels.foreach_get(pixels)
                if not np.isfinite(pixels).all():
                    bad.append(f"{where}.pixels")
            tree = getattr(block, "node_tree", None) if kind != "node_groups" else block
            if tree is not None:
                bad += node_tree_values(tree, where)
                if tree.animation_data is not None:
                    bad += keyframes(tree, f"{where}.node_tree")
    return bad


def keyframes(id_block: Any, where: str) -> list[str]:
    bad = []
    for fcurve in iter_fcurves(id_block):
        co = np.empty(2 * len(fcurve.keyframe_points), np.float32)
        fcurve.keyframe_points.foreach_get("co", co)
        if not np.isfinite(co).all():
            bad.append(f"{where} keyframes of {fcurve.data_path}[{fcurve.array_index}]")
    return bad


def evaluated_non_finite(frame: int) -> list[str]:
    """Non-finite world matrices and positions of the objects as evaluated on ``frame``."""
    scene = bpy.context.scene
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    bad = []
    for obj in scene.objects:
        evaluated = obj.evaluated_get(depsgraph)
        where = f"frame {frame}: {obj.name!r}"
        if not np.isfinite(np.array(evaluated.matrix_world)).all():
            bad.append(f"{where}.matrix_world")
        if obj.type not in ("MESH", "POINTCLOUD", "CURVES"):
            continue
        try:
            geometry = evaluated.evaluated_geometry()
        except (AttributeError, TypeError):  # bpy < 4.5, or an object the depsgraph does not evaluate (hidden)
            geometry = None
        parts = [evaluated.data] if geometry is None else [geometry.mesh, geometry.pointcloud, geometry.curves]
        for part in parts:
            if part is not None and "position" in part.attributes:
                bad += attribute_values([part.attributes["position"]], where)
    return bad


def empty_scene() -> None:
    """The scene emptied of every data-block an example may have made (faster than reading factory settings)."""
    if not bpy.data.scenes[0].get("fuzz_scene"):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.data.scenes[0]["fuzz_scene"] = True
    blocks = [block for kind in (*_DATA, "collections") if kind != "scenes" for block in getattr(bpy.data, kind, ())]
    bpy.data.batch_remove(blocks)
    bpy.context.scene.camera = None


def apply_and_check(topics: list[Topic], options: Any = None) -> None:
    empty_scene()
    planned = plan_topics(topics, options)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, int(REPLAY_S * FPS) + 1
    problems: list[str] = []
    apply_displays(planned.tracks, problems=problems)
    numbers = np.arange(scene.frame_start, scene.frame_end + 1)
    # as in a replay without robots or markers: the camera fits the displays, the lights and ground nothing
    frame_and_light(scene, Framing(planned.framing_points, np.zeros((0, 3)), numbers), camera="auto",
                    look="studio", ground_z=planned.ground_z)
    bad = scene_non_finite()
    for frame in (scene.frame_start, (scene.frame_start + scene.frame_end) // 2, scene.frame_end):
        bad += evaluated_non_finite(frame)
    assert not bad, bad


def update_and_check(steps: list[list[Topic]], options: Any = None) -> None:
    """Feed each step's topics to a live display mirror (decoded, checked and planned as ``apollo-blender live``
    does, 0.1 s apart) and show its changes in one live view (rewritten in place where a kind allows), checking
    what is planned and the scene after each step, and that every message skipped is reported."""
    empty_scene()
    reports: list[str] = []
    mirror = DisplayMirror(options, report=reports.append)
    view = LiveView()
    for step, topics in enumerate(steps):
        now_ns = (step + 1) * 100_000_000
        for topic in topics:
            mirror.feed(topic.name, topic.msgtype, [data for _, data in topic.messages], now_ns=now_ns)

        def lookup(target: str, source: str, now_ns: int = now_ns) -> np.ndarray | None:
            known = ("world", "base", "sensor")
            return T_world(source, now_ns) if target == "world" and source in known else None

        mirror.update(now_ns, lookup, "world", arm_robot())
        changed, removed = mirror.take_changes()
        view.apply(LiveFrame(None, 0, None, np.eye(4), "world", 0, 0, {}, displays=dict(mirror.tracks),
                             changed_displays=changed, removed_displays=removed))
        bad = [p for t in mirror.tracks.values() for p in non_finite(t.geometry, f"{t.topic} geometry")]
        bad += scene_non_finite() + evaluated_non_finite(bpy.context.scene.frame_current)
        assert not bad, bad
    for topic, skipped in mirror.skipped.items():
        assert not skipped or any(topic in line for line in reports), (topic, reports)


@fuzz_each_type(8)
def test_fuzzed_topics_apply_without_a_non_finite_value(msgtype: str, data: st.DataObject) -> None:
    apply_and_check(topics_for(msgtype, data.draw(fuzzed_topic(msgtype))), data.draw(display_options()))


@fuzz_each_type(4)
def test_fuzzed_topics_update_a_live_view_without_a_non_finite_value(msgtype: str, data: st.DataObject) -> None:
    fuzzed = [topics_for(msgtype, data.draw(fuzzed_topic(msgtype))) for _ in range(2)]
    update_and_check([valid_topics(msgtype), *fuzzed, valid_topics(msgtype)], data.draw(display_options()))


@each_corpus_case
def test_corpus_messages_apply_without_a_non_finite_value(msgtype: str, cdr: bytes) -> None:
    apply_and_check(corpus_topics(msgtype, cdr))
    update_and_check([valid_topics(msgtype), corpus_topics(msgtype, cdr)])


def test_the_check_sees_a_non_finite_value() -> None:
    empty_scene()
    mesh = bpy.data.meshes.new("bad")
    mesh.vertices.add(1)
    mesh.vertices[0].co = (float("nan"), 0.0, 0.0)
    obj = bpy.data.objects.new("bad", mesh)
    bpy.context.scene.collection.objects.link(obj)
    camera = bpy.data.cameras.new("cam")
    camera.shift_x = float("inf")
    assert any("meshes['bad'].attributes['position']" in b for b in scene_non_finite())
    assert any("cameras['cam'].shift_x" in b for b in scene_non_finite())
    assert evaluated_non_finite(1)
