"""The version-compatibility module on the installed bpy (5.0 in .venv, 4.5 in .venv-bpy45, 4.2 in .venv-bpy42)."""

from __future__ import annotations

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from apollo_blender_core.blender import compat  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_engine_ids_are_valid_for_this_blender() -> None:
    scene = bpy.context.scene
    for short in ("cycles", "EEVEE", "Workbench", "BLENDER_EEVEE_NEXT", "BLENDER_EEVEE"):
        ident = compat.set_engine(scene, short)
        assert scene.render.engine == ident
        assert compat.engine_name(ident) == compat.engine_name(short.upper())
    assert compat.engine_id("eevee") == ("BLENDER_EEVEE" if bpy.app.version >= (5, 0, 0) else "BLENDER_EEVEE_NEXT")


def test_unknown_engine_names_the_choices() -> None:
    with pytest.raises(RenderError, match=r"unknown render engine 'povray'.*CYCLES"):
        compat.engine_id("povray")


def test_video_and_image_output_settings() -> None:
    scene = bpy.context.scene
    compat.set_video_output(scene)
    assert scene.render.image_settings.file_format == "FFMPEG"
    assert scene.render.ffmpeg.codec == "H264"
    compat.set_image_output(scene, "PNG")
    assert scene.render.image_settings.file_format == "PNG"


def test_fcurve_for_creates_once_and_evaluates() -> None:
    obj = bpy.data.objects.new("probe", None)
    bpy.context.scene.collection.objects.link(obj)
    first = compat.fcurve_for(obj, "location", 2, group="motion")
    again = compat.fcurve_for(obj, "location", 2, group="motion")
    assert first == again
    assert compat.find_fcurve(obj, "location", 2) == first
    assert compat.find_fcurve(obj, "location", 1) is None
    assert first.group is not None and first.group.name == "motion"
    first.keyframe_points.insert(1.0, 0.0)
    first.keyframe_points.insert(11.0, 2.0)
    bpy.context.scene.frame_set(6)
    assert obj.location[2] == pytest.approx(1.0, abs=1e-6)
    assert [fc.data_path for fc in compat.iter_fcurves(obj)] == ["location"]
    compat.clear_keyframe_points(first)
    assert len(first.keyframe_points) == 0


def test_material_transparency_settings() -> None:
    material = bpy.data.materials.new("glass")
    compat.configure_material_transparency(material)
    if hasattr(material, "surface_render_method"):
        assert material.surface_render_method == "BLENDED"
    assert compat.ensure_node_tree(material) is not None
