"""The paper look of each render engine (:func:`apply_look`): the Standard view, the white world, the ground's grey
and Workbench's studio light, shadows, cavity and colour mode.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.attribute_colors import fade_object_colors, show_object_colors, shows_attribute_colors
from apollo_blender_core.blender.displays.points import MESH_POINTS_INPUT
from apollo_blender_core.blender.displays.spans import set_display_input
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, FADE_PROPERTY, MESH_COLORS_PROPERTY
from apollo_blender_core.blender.scene.ground_plane import GROUND_CATCHER_PROPERTY, GROUND_NAME, GROUND_RGBA_PROPERTY
from apollo_blender_core.blender.scene.object_bounds import mesh_like, rendered_objects
from apollo_blender_core.blender.scene.world_color import PAPER_AMBIENT, PAPER_BACKGROUND_RGB, set_world_color
from apollo_blender_core.errors import RenderError

QUALITIES = ("draft", "preview", "final")
TRANSLUCENT_ALPHA = 0.999
WORKBENCH_STUDIO_EXPOSURE = 0.7
WORKBENCH_GROUND_GAIN = 1.25
"""Factor on the ground's colour under Workbench's studio light, which lights an upward face seen from the default
camera height at about a third of its colour: with it (and the exposure) the ground shows light, not mid-grey."""
WORKBENCH_SHADOW_TRAVEL = (-0.2, 0.25, -1.0)
"""World direction Workbench's shadow light travels: from high above, away from the default camera, so the
subject's shadow falls on the ground beside it."""


def apply_look(scene: Any | None = None, quality: str = "preview") -> Any:
    """Give ``scene``'s render engine the paper look; returns the scene. Call it after choosing the engine.

    Every engine: the Standard view transform, so a colour in the scene is that colour in the picture (the film
    views AgX and Filmic wash light colours out), the white world is a white background and the ground plane a light
    grey square (a Cycles shadow catcher only when the background is transparent); a scene without a world gets the
    paper's white one. Workbench: studio
    light with soft shadows cast from above onto the ground plane (its colour raised by
    :data:`WORKBENCH_GROUND_GAIN`) and cavity; its *Attribute* colour mode, which shows per-point colours, with
    every object's colour brought there (:mod:`apollo_blender_core.blender.attribute_colors`), and points drawn as
    mesh spheres (it draws point clouds grey). When no visible object has colours of its own (per point, per vertex,
    per cell) it shows ``obj.color`` directly, and when some visible object is translucent it shows ``obj.color``
    with alpha (the *Attribute* mode is opaque), in flat light, because its studio light greys out colours seen
    through alpha; but when colours of their own show too (a trail by time, a scan by range), those keep the
    *Attribute* mode and studio light, and the translucent objects are drawn opaque there, their colour faded over
    the world's by their alpha; objects marked to fade (``apollo_fade``: a figure's older ghosts) are not
    translucent there but opaque, their colour mixed with the world's by their alpha, so they keep the studio light
    and the colours of everything else. EEVEE: soft shadows and ray tracing, except in a draft (on software OpenGL
    they cost half of a draft's time). ``quality`` (``draft``, ``preview``, ``final``) picks the Workbench
    anti-aliasing: ``draft`` one pass with the post-process filter (FXAA), so text edges stay smooth at 1 sample,
    and no cast shadows (on software OpenGL they cost about eight times the rest of a Workbench frame).
    """
    scene = scene or bpy.context.scene
    if quality not in QUALITIES:
        raise RenderError(f"unknown quality {quality!r}; choose one of {', '.join(QUALITIES)}")
    engine = compat.engine_name(scene.render.engine)
    if scene.world is None:  # Blender draws no world black: a figure's background is the paper's white
        set_world_color(PAPER_BACKGROUND_RGB, PAPER_AMBIENT, scene=scene)
    _show_fades(scene, engine == "WORKBENCH")
    if engine == "WORKBENCH":
        _workbench_look(scene, quality)
    else:  # EEVEE and Cycles draw alpha themselves
        fade_object_colors(scene, None)
    scene.view_settings.view_transform = "Standard"
    # Workbench's studio light leaves light colours (the ground seen at a grazing angle) mid-grey
    studio = engine == "WORKBENCH" and scene.display.shading.light == "STUDIO"
    scene.view_settings.exposure = WORKBENCH_STUDIO_EXPOSURE if studio else 0.0
    scene.view_settings.look = "None"
    if engine == "EEVEE":  # on software OpenGL a draft's shadows and ray tracing cost half its time
        scene.eevee.use_shadows = quality != "draft"
        scene.eevee.use_raytracing = quality != "draft"
        scene.eevee.shadow_ray_count = 2 if quality == "final" else 1
    for obj in scene.objects:
        # Workbench draws point clouds grey, EEVEE their points as flat diamonds: both get mesh spheres
        set_display_input(obj, MESH_POINTS_INPUT, engine != "CYCLES")
    ground = scene.objects.get(GROUND_NAME)
    if ground is not None and GROUND_RGBA_PROPERTY in ground:
        *rgb, alpha = ground[GROUND_RGBA_PROPERTY]
        gain = WORKBENCH_GROUND_GAIN if studio else 1.0
        ground.color = [*(gain * c for c in rgb), alpha]
        ground.data.color_attributes[COLOR_ATTRIBUTE].data.foreach_set("color", list(ground.color) * 4)
    if ground is not None and GROUND_CATCHER_PROPERTY in ground:  # opaque: the same grey ground in every engine
        ground.is_shadow_catcher = bool(ground[GROUND_CATCHER_PROPERTY]) and scene.render.film_transparent
    return scene


def _world_rgb(scene: Any) -> Any:
    return np.asarray(scene.world.color if scene.world is not None else PAPER_BACKGROUND_RGB, np.float64)


def _is_ground(obj: Any) -> bool:
    """Whether ``obj`` is the ground plane, whose colour attribute only repeats its one colour."""
    return bool(obj.name == GROUND_NAME)


def _show_fades(scene: Any, workbench: bool) -> None:
    """Objects marked with ``apollo_fade``: in Workbench opaque, their colour mixed with the world colour by their
    alpha (and their mesh's own colours replaced by the mean colour, which Workbench shows of them anyway); in EEVEE
    and Cycles their colour, alpha and mesh colours as marked."""
    world = _world_rgb(scene)
    for obj in scene.objects:
        fade = obj.get(FADE_PROPERTY)
        if fade is None:
            continue
        *rgb, alpha, mesh_colors = (float(v) for v in fade)
        if workbench:
            obj.color = [*(alpha * np.asarray(rgb) + (1.0 - alpha) * world), 1.0]
            obj[MESH_COLORS_PROPERTY] = 0.0
        else:
            obj.color = [*rgb, alpha]
            obj[MESH_COLORS_PROPERTY] = mesh_colors


def _workbench_look(scene: Any, quality: str) -> None:
    shading = scene.display.shading
    translucent = _has_translucent_objects(scene)
    shown = _visible_mesh_like(scene)
    # object colours alone: Workbench shows them itself (the modifiers would cost 3-4x a frame of 2000 markers);
    # with translucent objects too, only colours that carry data (a trail by time, a scan by range) are worth
    # drawing those objects opaque for, faded over the world like a faded ghost
    attribute_mode = any(shows_attribute_colors(obj) for obj in shown if not (translucent and _is_ground(obj)))
    shading.light = "FLAT" if translucent and not attribute_mode else "STUDIO"
    shading.color_type = "VERTEX" if attribute_mode else "OBJECT"
    if attribute_mode:
        show_object_colors(scene)
    fade_object_colors(scene, _world_rgb(scene) if attribute_mode and translucent else None)
    shading.studio_light = "Default"
    shading.use_world_space_lighting = False
    shading.show_shadows = quality != "draft"  # cast shadows cost ~8 passes on software OpenGL: drafts go without
    shading.shadow_intensity = 0.4
    shading.show_cavity = True
    shading.cavity_type = "WORLD"
    shading.cavity_ridge_factor = 0.6
    shading.cavity_valley_factor = 0.8
    shading.show_object_outline = False
    shading.show_specular_highlight = False
    shading.show_backface_culling = False
    scene.display.shadow_focus = 0.6  # soft edges
    scene.display.shadow_shift = 0.05
    # Workbench reads the light's direction (x, y, z) as the world direction (-x, z, -y) it travels
    travel = np.asarray(WORKBENCH_SHADOW_TRAVEL) / np.linalg.norm(WORKBENCH_SHADOW_TRAVEL)
    scene.display.light_direction = (float(-travel[0]), float(-travel[2]), float(travel[1]))
    scene.display.render_aa = {"draft": "FXAA", "preview": "8", "final": "16"}[quality]


def _visible_mesh_like(scene: Any) -> list[Any]:
    return [obj for obj in rendered_objects(scene) if mesh_like(obj)]


def _has_translucent_objects(scene: Any) -> bool:
    """Whether a visible mesh-like object of ``scene`` has (or is keyed to) an alpha below 1."""
    for obj in _visible_mesh_like(scene):
        fcurve = compat.find_fcurve(obj, "color", 3)
        if obj.color[3] < TRANSLUCENT_ALPHA or (
                fcurve is not None and any(k.co[1] < TRANSLUCENT_ALPHA for k in fcurve.keyframe_points)):
            return True
    return False
