"""Bulk keyframing: values evaluate back exactly, ranges replace keys, visibility spans are CONSTANT."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from apollo_blender_core.blender import animation, compat  # noqa: E402
from apollo_blender_core.errors import ReplayError  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _empty(name: str = "probe") -> object:
    obj = bpy.data.objects.new(name, None)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def test_keyframe_channel_evaluates_to_values_and_linear_midpoints() -> None:
    obj = _empty()
    frames = np.arange(1, 101)
    values = np.sin(frames / 7.0)
    fcurve = animation.keyframe_channel(obj, "rotation_euler", 2, frames, values, group="joint")
    assert len(fcurve.keyframe_points) == 100
    assert {k.interpolation for k in fcurve.keyframe_points} == {"LINEAR"}
    scene = bpy.context.scene
    for k in (1, 37, 100):
        scene.frame_set(k)
        assert obj.rotation_euler[2] == pytest.approx(values[k - 1], abs=1e-6)
    scene.frame_set(10, subframe=0.5)
    assert obj.rotation_euler[2] == pytest.approx(0.5 * (values[9] + values[10]), abs=1e-6)


def test_rewriting_a_range_replaces_only_its_keys() -> None:
    obj = _empty()
    animation.keyframe_channel(obj, "location", 0, np.arange(0, 20), np.zeros(20))
    fcurve = animation.keyframe_channel(obj, "location", 0, [5.0, 7.5, 10.0], [1.0, 2.0, 3.0], interpolation="CONSTANT")
    frames, values = animation.fcurve_keys(fcurve)
    expected_frames = [0, 1, 2, 3, 4, 5, 7.5, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
    np.testing.assert_allclose(frames, expected_frames)
    assert values[frames == 7.5][0] == pytest.approx(2.0)
    assert np.count_nonzero(values) == 3
    interp = {round(k.co[0], 2): k.interpolation for k in fcurve.keyframe_points}
    assert interp[7.5] == "CONSTANT" and interp[4.0] == "LINEAR" and interp[11.0] == "LINEAR"
    bpy.context.scene.frame_set(8)
    assert obj.location[0] == pytest.approx(2.0)


def test_full_rewrite_replaces_everything_and_unsorted_input_is_sorted() -> None:
    obj = _empty()
    animation.keyframe_channel(obj, "location", 1, [1, 2, 3], [1, 1, 1])
    fcurve = animation.keyframe_channel(obj, "location", 1, [3, 1, 2], [30, 10, 20])
    frames, values = animation.fcurve_keys(fcurve)
    np.testing.assert_allclose(frames, [1, 2, 3])
    np.testing.assert_allclose(values, [10, 20, 30])


def test_keyframe_channels_and_scalar_broadcast() -> None:
    obj = _empty()
    curves = animation.keyframe_channels(obj, "location", [1, 2], [[1, 2, 3], [4, 5, 6]])
    assert len(curves) == 3
    animation.keyframe_channel(obj, "scale", 0, [1, 2, 3], 2.5)
    bpy.context.scene.frame_set(2)
    np.testing.assert_allclose(tuple(obj.location), (4, 5, 6), atol=1e-6)
    assert obj.scale[0] == pytest.approx(2.5)


def test_bad_input_is_reported() -> None:
    obj = _empty("bad")
    with pytest.raises(ReplayError, match="3 frames but 2 values"):
        animation.keyframe_channel(obj, "location", 0, [1, 2, 3], [0, 1])
    with pytest.raises(ReplayError, match="frame 2 is given twice"):
        animation.keyframe_channel(obj, "location", 0, [1, 2, 2], [0, 1, 2])
    with pytest.raises(ReplayError, match="unknown keyframe interpolation 'smooth'"):
        animation.keyframe_channel(obj, "location", 0, [1], [0], interpolation="smooth")
    with pytest.raises(ReplayError, match="NaN"):
        animation.keyframe_channel(obj, "location", 0, [1], [np.nan])
    with pytest.raises(ReplayError, match="ends before it starts"):
        animation.keyframe_visibility_spans(obj, [(5, 2)])


def test_visibility_spans_key_hide_render_and_viewport() -> None:
    obj = _empty()
    animation.keyframe_visibility_spans(obj, [(10, 20), (18, 25), (40, 41)])
    for data_path in ("hide_render", "hide_viewport"):
        fcurve = compat.find_fcurve(obj, data_path, 0)
        assert {k.interpolation for k in fcurve.keyframe_points} == {"CONSTANT"}
    scene = bpy.context.scene
    expected = {1: True, 9: True, 10: False, 19: False, 24: False, 25: True, 39: True, 40: False, 41: True, 90: True}
    for frame, hidden in expected.items():
        scene.frame_set(frame)
        assert obj.hide_render is hidden, frame
        assert obj.hide_viewport is hidden, frame


def test_visibility_keys_for_spans_merges_overlaps() -> None:
    frames, visible = animation.visibility_keys_for_spans([(3, 6), (1, 4)], hidden_before=0)
    np.testing.assert_allclose(frames, [0, 1, 6])
    assert visible.tolist() == [False, True, False]


def test_unknown_property_or_index_is_reported() -> None:
    obj = _empty("typo")
    with pytest.raises(ReplayError, match="no property 'locaton'"):
        animation.keyframe_channel(obj, "locaton", 0, [1], [1])
    with pytest.raises(ReplayError, match=r"index 5 is outside 0\.\.2"):
        animation.keyframe_channel(obj, "location", 5, [1], [1])


@pytest.mark.parametrize("interpolation", ["LINEAR", "BEZIER", "CONSTANT"])
def test_frame_by_frame_appends_match_one_bulk_write(interpolation: str) -> None:
    one_by_one, bulk = _empty("one_by_one"), _empty("bulk")
    frames = np.arange(1, 31)
    values = np.cos(frames / 4.0)
    for frame, value in zip(frames, values, strict=True):
        animation.keyframe_channel(one_by_one, "location", 0, [frame], [value], interpolation=interpolation)
    animation.keyframe_channel(bulk, "location", 0, frames, values, interpolation=interpolation)
    a = compat.find_fcurve(one_by_one, "location", 0)
    b = compat.find_fcurve(bulk, "location", 0)
    np.testing.assert_allclose(animation.fcurve_keys(a)[1], animation.fcurve_keys(b)[1])
    assert {k.interpolation for k in a.keyframe_points} == {interpolation}
    b.update()  # the reference: handles computed the standard way
    for frame in (1.0, 7.5, 12.25, 29.9):
        assert a.evaluate(frame) == pytest.approx(b.evaluate(frame), abs=1e-6), frame


def test_rewriting_subframe_keys_never_duplicates_them() -> None:
    obj = _empty()
    frames = np.array([1.0, 10.1, 10.3, 20.7])
    animation.keyframe_channel(obj, "location", 0, frames, [0, 1, 2, 3])
    for start in (10.1, 10.3):
        fcurve = animation.keyframe_channel(obj, "location", 0, [start, 20.7], [5, 6])
    key_frames, _ = animation.fcurve_keys(fcurve)
    assert np.all(np.diff(key_frames) > 0)
    np.testing.assert_allclose(key_frames, [1.0, 10.1, 10.3, 20.7], atol=1e-5)


def test_other_id_types_key_too() -> None:
    scene = bpy.context.scene
    scene["apollo_probe"] = 0.0
    animation.keyframe_channel(scene, '["apollo_probe"]', 0, [1, 11], [0.0, 10.0])
    material = bpy.data.materials.new("probe")
    tree = compat.ensure_node_tree(material)
    bsdf = next(node for node in tree.nodes if node.bl_idname == "ShaderNodeBsdfPrincipled")
    path = f'nodes["{bsdf.name}"].inputs["Roughness"].default_value'
    animation.keyframe_channel(tree, path, 0, [1, 11], [0.0, 1.0])
    scene.frame_set(6)
    assert scene["apollo_probe"] == pytest.approx(5.0)
    assert bsdf.inputs["Roughness"].default_value == pytest.approx(0.5, abs=1e-6)


def test_keyframe_block_keys_every_channel_like_keyframe_channel() -> None:
    block, single = _empty("block"), _empty("single")
    frames = np.array([4.0, 1.0, 3.0, 2.0])  # unsorted: every column follows the frames' order
    values = np.array([[40, -4], [10, -1], [30, -3], [20, -2]], dtype=np.float64)
    animation.keyframe_channel(block, "location", 1, [0, 2.5, 9], [7, 8, 9])  # a key inside the range goes
    curves = animation.keyframe_block([(block, "location", 0, "g"), (block, "location", 1, "g")], frames, values,
                                      interpolation="CONSTANT")
    animation.keyframe_channel(single, "location", 0, frames, values[:, 0], interpolation="CONSTANT")
    np.testing.assert_allclose(animation.fcurve_keys(curves[0])[0], [1, 2, 3, 4])
    np.testing.assert_allclose(animation.fcurve_keys(curves[0])[1],
                               animation.fcurve_keys(compat.find_fcurve(single, "location", 0))[1])
    frames_1, values_1 = animation.fcurve_keys(curves[1])
    np.testing.assert_allclose(frames_1, [0, 1, 2, 3, 4, 9])
    np.testing.assert_allclose(values_1, [7, -1, -2, -3, -4, 9])
    kinds = [(k.interpolation, k.handle_left_type, k.easing) for k in curves[1].keyframe_points]
    assert kinds[0] == kinds[-1] == ("LINEAR", "AUTO_CLAMPED", "AUTO")  # kept keys keep their kind
    assert {kind[0] for kind in kinds[1:-1]} == {"CONSTANT"}


def test_keyframe_block_checks_every_path_before_writing() -> None:
    obj = _empty("checked")
    with pytest.raises(ReplayError, match=r"checked\.location\[7\]: index 7 is outside"):
        animation.keyframe_block([(obj, "location", 0, None), (obj, "location", 7, None)], [1, 2],
                                 np.zeros((2, 2)))
    assert compat.find_fcurve(obj, "location", 0) is None
    with pytest.raises(ReplayError, match="2 frames but 3 values"):
        animation.keyframe_block([(obj, "location", 0, None)], [1, 2], np.zeros((3, 1)))
