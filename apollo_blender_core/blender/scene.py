"""Scene helpers: a camera that frames chosen objects over a frame range, lighting presets, a ground plane
(a shadow catcher in Cycles), the world colour, the look of each engine (:func:`apply_look`) and saving the
``.blend``.

The placement maths lives in :mod:`apollo_blender_core.planning.scene_geometry` (pure, tested without Blender).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.attribute_colors import show_object_colors, shows_attribute_colors
from apollo_blender_core.blender.displays.points import MESH_POINTS_INPUT
from apollo_blender_core.blender.displays.spans import set_display_input
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE, MESH_COLORS_PROPERTY, assign_shared_material
from apollo_blender_core.blender.primitives import FACE_CAMERA_CONSTRAINT, flush_primitives
from apollo_blender_core.errors import RenderError
from apollo_blender_core.planning.scene_geometry import (
    frame_points,
    lens_tangents,
    light_placements,
    view_direction,
)

LIGHT_PROPERTY = "apollo_light"
GROUND_NAME = "apollo_ground"
MAX_FRAMING_SAMPLES = 60
QUALITIES = ("draft", "preview", "final")
PAPER_BACKGROUND_RGB = (1.0, 1.0, 1.0)
"""Linear RGB of the paper look's background (the world colour)."""
PAPER_AMBIENT = 0.4
"""Strength at which the paper look's white world lights the scene in EEVEE and Cycles (camera rays see it at 1:
white); with the lighting presets' powers an upward face shows about its own colour."""
GROUND_RGBA = (0.92, 0.92, 0.92, 1.0)
"""Linear RGBA of the ground plane: a shade off the white background, so that it is there without dominating."""
TRANSLUCENT_ALPHA = 0.999
WORKBENCH_STUDIO_EXPOSURE = 0.7
WORKBENCH_GROUND_GAIN = 1.25
"""Factor on the ground's colour under Workbench's studio light, which lights an upward face seen from the default
camera height at about a third of its colour: with it (and the exposure) the ground shows light, not mid-grey."""
WORKBENCH_SHADOW_TRAVEL = (-0.2, 0.25, -1.0)
"""World direction Workbench's shadow light travels: from high above, away from the default camera, so the
subject's shadow falls on the ground beside it."""
GROUND_SIZE_FACTOR = 1.5
_GROUND_RGBA_PROPERTY = "apollo_ground_rgba"
_GROUND_CATCHER_PROPERTY = "apollo_ground_shadow_catcher"


def clear_scene(scene: Any | None = None) -> Any:
    """Remove every object of ``scene`` (the factory cube, light and camera included) and orphaned data;
    returns the scene. Use it at the top of a script that builds a figure from nothing."""
    scene = scene or bpy.context.scene
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for collection in list(scene.collection.children):
        if collection.users <= 1 and not collection.objects and not collection.children:
            bpy.data.collections.remove(collection)
    for datablocks in (bpy.data.meshes, bpy.data.cameras, bpy.data.lights, bpy.data.curves):
        for block in list(datablocks):
            if block.users == 0:
                datablocks.remove(block)
    return scene


def set_world_color(color: ArrayLike = (1.0, 1.0, 1.0), strength: float = 1.0, scene: Any | None = None) -> Any:
    """Background colour (linear RGB) for every engine, and ambient light of that colour times ``strength`` for
    EEVEE and Cycles; returns the world.

    Workbench draws ``world.color``. EEVEE and Cycles show the colour itself to camera rays (with the Standard view,
    :func:`apply_look`, white is white in the picture) and light the scene with it at ``strength`` (a Light Path
    node mixes the two Background shaders), so a light background need not flood the subject with light.
    """
    scene = scene or bpy.context.scene
    rgb = np.asarray(color, dtype=np.float64).reshape(-1)[:3]
    if rgb.size != 3 or not np.all(np.isfinite(rgb)) or strength < 0:
        raise RenderError(f"world colour must be linear RGB (3 numbers) and strength >= 0, got {color!r}, {strength}")
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = [float(c) for c in rgb]
    tree = compat.ensure_node_tree(world)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    path = nodes.new("ShaderNodeLightPath")
    lighting, seen = nodes.new("ShaderNodeBackground"), nodes.new("ShaderNodeBackground")
    for background, value in ((lighting, strength), (seen, 1.0)):
        background.inputs["Color"].default_value = (*[float(c) for c in rgb], 1.0)
        background.inputs["Strength"].default_value = float(value)
    mix = nodes.new("ShaderNodeMixShader")
    links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    links.new(lighting.outputs["Background"], mix.inputs[1])
    links.new(seen.outputs["Background"], mix.inputs[2])
    links.new(mix.outputs["Shader"], nodes.new("ShaderNodeOutputWorld").inputs["Surface"])
    for x, node in enumerate((path, lighting, mix)):
        node.location = (x * 250.0 - 500.0, 0.0)
    seen.location = (-250.0, -200.0)
    return world


def _mesh_like(obj: Any) -> bool:
    return obj.type in {"MESH", "CURVE", "FONT", "SURFACE", "META"}


def _with_children(objects: Iterable[Any]) -> list[Any]:
    out: list[Any] = []
    seen: set[str] = set()
    stack = list(objects)
    while stack:
        obj = stack.pop()
        if obj.name in seen:
            continue
        seen.add(obj.name)
        out.append(obj)
        stack.extend(obj.children)
    return out


def _resolve_objects(objects: Any) -> list[Any]:
    """Objects from a list of objects / names, a collection, an object, or anything with ``.objects``."""
    if objects is None:
        return [obj for obj in bpy.context.scene.objects if _mesh_like(obj)]
    if isinstance(objects, bpy.types.Collection):
        return list(objects.all_objects)
    if isinstance(objects, bpy.types.Object):
        return [objects]
    collection = getattr(objects, "collection", None)
    if isinstance(collection, bpy.types.Collection):  # a ChainBlender, a primitive set
        return list(collection.all_objects)
    if hasattr(objects, "objects") and not isinstance(objects, (list, tuple)):
        inner = objects.objects
        return _resolve_objects(list(inner() if callable(inner) else inner))
    resolved = []
    for item in objects:
        if isinstance(item, str):
            obj = bpy.data.objects.get(item)
            if obj is None:
                raise RenderError(f"no object named {item!r} to frame; check the name (bpy.data.objects)")
            resolved.append(obj)
        elif isinstance(item, (list, tuple)):
            resolved.extend(_resolve_objects(item))
        else:
            resolved.extend(_resolve_objects(item))
    return resolved


def world_bounding_points(
    objects: Any, frames: Sequence[int] | None = None, scene: Any | None = None
) -> NDArray[np.float64]:
    """World-space bounding-box corners ``(k, 3)`` of the visible geometry of ``objects`` (and their children)
    at each of ``frames`` (default: the current frame). The scene is returned to its current frame."""
    scene = scene or bpy.context.scene
    flush_primitives()
    chosen = [obj for obj in _with_children(_resolve_objects(objects)) if _mesh_like(obj)]
    if not chosen:
        raise RenderError("nothing to frame: the chosen objects hold no meshes, curves or text")
    current = scene.frame_current
    sample_frames = [current] if frames is None else list(frames)
    corners: list[NDArray[np.float64]] = []
    try:
        for frame in sample_frames:
            if frames is not None:
                scene.frame_set(int(frame))
            depsgraph = bpy.context.evaluated_depsgraph_get()
            for obj in chosen:
                if obj.hide_render:
                    continue
                # the evaluated object: curves, text and modifiers only have their real extent there
                evaluated = obj.evaluated_get(depsgraph)
                box = _evaluated_box(evaluated)
                if box is None:
                    continue
                M = np.array(evaluated.matrix_world, dtype=np.float64)
                corners.append(box @ M[:3, :3].T + M[:3, 3])
    finally:
        if frames is not None:
            scene.frame_set(current)
    if not corners:
        raise RenderError("nothing to frame: the chosen objects are hidden or empty on every sampled frame")
    return np.concatenate(corners, axis=0)


def _evaluated_box(evaluated: Any) -> NDArray[np.float64] | None:
    """Local bounding-box corners (8, 3) of an evaluated object, or None when it has no geometry."""
    if evaluated.type == "MESH":
        box = np.array([tuple(c) for c in evaluated.bound_box], dtype=np.float64)
        return box if len(evaluated.data.vertices) else None
    # curves and text: bound_box of an empty curve is a unit cube placeholder, so measure the evaluated mesh
    mesh = evaluated.to_mesh()
    try:
        n = len(mesh.vertices)
        if n == 0:
            return None
        co = np.empty(3 * n, dtype=np.float64)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(n, 3)
        lo, hi = co.min(axis=0), co.max(axis=0)
        return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                         for k in (0, 1)])
    finally:
        evaluated.to_mesh_clear()


def _sample_frames(frame_range: tuple[int, int] | None) -> list[int] | None:
    if frame_range is None:
        return None
    start, end = int(frame_range[0]), int(frame_range[1])
    if end < start:
        raise RenderError(f"frame_range end {end} is before its start {start}")
    count = min(end - start + 1, MAX_FRAMING_SAMPLES)
    return sorted({round(float(f)) for f in np.linspace(start, end, count)})


def frame_camera(
    objects: Any = None,
    *,
    frame_range: tuple[int, int] | None = None,
    azimuth_deg: float = -50.0,
    elevation_deg: float = 22.0,
    direction: ArrayLike | None = None,
    lens_mm: float = 50.0,
    margin: float = 0.06,
    orthographic: bool = False,
    resolution: Sequence[int] | None = None,
    camera: Any | None = None,
    scene: Any | None = None,
    points: ArrayLike | None = None,
) -> Any:
    """Aim a camera so ``objects`` fill the picture on every frame of ``frame_range``; returns the camera object.

    Args:
        objects: objects, names, a collection, or a robot/primitive set (anything with ``.objects``); children
            are included. Default: every mesh in the scene.
        frame_range: ``(start, end)``: frame the union of the objects' extents over these frames (sampled).
        azimuth_deg, elevation_deg: viewing direction (from +x about +z; above the ground). Ignored when
            ``direction`` (subject -> camera vector) is given.
        lens_mm: focal length (36 mm sensor). ``orthographic`` uses an orthographic camera instead.
        margin: free border on the tightest side, as a fraction of the picture.
        resolution: ``(width, height)`` the picture will have (default: the scene's); sets the scene's.
        camera: reuse this camera object (default: the scene camera, created when missing).
        points: world points ``(n, 3)`` to frame instead of the objects' geometry (e.g. a replay's planned
            framing); ``objects`` and ``frame_range`` are then not used.
    """
    scene = scene or bpy.context.scene
    if resolution is not None:
        scene.render.resolution_x, scene.render.resolution_y = (int(v) for v in resolution)
    width = scene.render.resolution_x * scene.render.resolution_percentage // 100
    height = scene.render.resolution_y * scene.render.resolution_percentage // 100
    framed = (world_bounding_points(objects, _sample_frames(frame_range), scene) if points is None
              else np.asarray(points, dtype=np.float64).reshape(-1, 3))
    d = view_direction(azimuth_deg, elevation_deg) if direction is None else np.asarray(direction, dtype=float)
    cam = camera or scene.camera
    if cam is None:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
    data = cam.data
    data.sensor_fit = "AUTO"
    data.sensor_width = 36.0
    data.lens = float(lens_mm)
    tx, ty = lens_tangents(data.lens, data.sensor_width, width, height)
    placement = frame_points(framed, d, tan_half_x=tx, tan_half_y=ty, margin=margin)
    _place_camera(cam, placement, orthographic=orthographic)
    scene.camera = cam
    _retarget_face_camera(cam)
    return cam


def _place_camera(cam: Any, placement: Any, *, orthographic: bool = False) -> None:
    """Put ``cam`` where a planned :class:`~apollo_blender_core.planning.scene_geometry.CameraPlacement` says."""
    data = cam.data
    cam.rotation_mode = "QUATERNION"
    cam.rotation_quaternion = [float(v) for v in placement.rotation_wxyz]
    cam.location = [float(v) for v in placement.location]
    if orthographic:
        data.type = "ORTHO"
        data.ortho_scale = placement.ortho_scale
        cam.location = [float(v) for v in placement.location + placement.rotation[:, 2] * placement.distance]
    else:
        data.type = "PERSP"
    data.clip_start = placement.clip_start
    data.clip_end = placement.clip_end + (placement.distance if orthographic else 0.0)


def apply_picture_camera(picture: Any, scene: Any | None = None) -> Any:
    """The scene camera (created when missing) as a planned
    :class:`~apollo_blender_core.planning.picture.PictureCamera` says: placement, lens, sensor, and the scene's
    resolution set to the picture's; returns the camera object."""
    scene = scene or bpy.context.scene
    cam = scene.camera
    if cam is None:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
    scene.render.resolution_x, scene.render.resolution_y = (int(v) for v in picture.resolution)
    scene.render.resolution_percentage = 100
    cam.data.sensor_fit = "AUTO"
    cam.data.sensor_width = float(picture.sensor_mm)
    cam.data.lens = float(picture.lens_mm)
    _place_camera(cam, picture.placement)
    scene.camera = cam
    _retarget_face_camera(cam)
    return cam


def _retarget_face_camera(camera: Any) -> None:
    for obj in bpy.data.objects:
        constraint = obj.constraints.get(FACE_CAMERA_CONSTRAINT)
        if constraint is not None:
            constraint.target = camera


def _subject_bounds(objects: Any, scene: Any,
                    points: ArrayLike | None = None) -> tuple[NDArray[np.float64], float, float]:
    """Centre (3,), diagonal (m) and lowest z of ``points (n, 3)``, else of ``objects`` (default: all meshes in
    the scene)."""
    if points is not None:
        chosen = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    else:
        try:
            chosen = world_bounding_points(objects, None, scene)
        except RenderError:
            chosen = np.zeros((0, 3))
    if len(chosen) == 0:
        return np.zeros(3), 1.0, 0.0
    lo, hi = chosen.min(axis=0), chosen.max(axis=0)
    return 0.5 * (lo + hi), float(np.linalg.norm(hi - lo)), float(lo[2])


def add_lighting(preset: str = "studio", objects: Any = None, *, scene: Any | None = None,
                 replace: bool = True, points: ArrayLike | None = None) -> list[Any]:
    """Add a lighting preset sized and aimed to ``objects`` (default: every mesh); returns the light objects.

    Presets: ``studio`` (key, fill, rim area lights), ``soft`` (a large overhead area light + faint sun), ``sun``
    (one sun, crisp shadows), ``flat`` (no lights: world colour only). With ``replace`` earlier preset lights go.
    Workbench ignores lights (it has its own studio lighting); EEVEE and Cycles use them. ``points (n, 3)``:
    size and aim the rig to these world points instead of ``objects``.
    """
    scene = scene or bpy.context.scene
    centre, size, _ = _subject_bounds(objects, scene, points)
    placements = light_placements(preset, centre, size)
    if replace:
        for obj in [o for o in scene.objects if o.get(LIGHT_PROPERTY)]:
            data = obj.data
            bpy.data.objects.remove(obj, do_unlink=True)
            if data is not None and data.users == 0:
                bpy.data.lights.remove(data)
    lights = []
    for spec, location, rotation_wxyz, power, light_size in placements:
        data = bpy.data.lights.new(f"{preset}_{spec.name}", spec.kind)
        data.color = spec.color
        data.energy = power
        if spec.kind == "AREA":
            data.shape = "DISK"
            data.size = light_size
        elif spec.kind == "SUN":
            data.angle = np.radians(3.0)
        obj = bpy.data.objects.new(f"{preset}_{spec.name}", data)
        obj.rotation_mode = "QUATERNION"
        obj.location = [float(v) for v in location]
        obj.rotation_quaternion = [float(v) for v in rotation_wxyz]
        obj[LIGHT_PROPERTY] = preset
        scene.collection.objects.link(obj)
        lights.append(obj)
    return lights


def add_ground_plane(
    objects: Any = None,
    *,
    z: float | None = 0.0,
    size: float | None = None,
    color: ArrayLike = GROUND_RGBA,
    shadow_catcher: bool = True,
    scene: Any | None = None,
    points: ArrayLike | None = None,
) -> Any:
    """A square ground plane under ``objects``; returns the plane object (replacing an earlier one).

    Args:
        z: height of the plane (default 0: where RViz draws its grid, the plane an arm is mounted on or a mobile
            robot drives on); None puts it under the lowest point.
        size: edge length in m (default: :data:`GROUND_SIZE_FACTOR` x the objects' extent, at least 0.5 m: a
            stage under the subject that catches its shadow, not a floor to the horizon).
        color: linear RGBA shown by Workbench/EEVEE (default :data:`GROUND_RGBA`, a light grey).
        shadow_catcher: in a Cycles render with a transparent background the plane then only shows the shadows
            cast on it (for compositing); an opaque render shows it as the other engines do (:func:`apply_look`).
        points: world points ``(n, 3)`` to place the plane under instead of ``objects``.
    """
    scene = scene or bpy.context.scene
    centre, extent, lowest = _subject_bounds(objects, scene, points)
    height = lowest if z is None else float(z)
    edge = float(size) if size is not None else max(GROUND_SIZE_FACTOR * extent, 0.5)
    if edge <= 0:
        raise RenderError(f"ground plane size must be > 0 metres, got {size}")
    old = bpy.data.objects.get(GROUND_NAME)
    if old is not None:
        bpy.data.objects.remove(old, do_unlink=True)
    half = 0.5 * edge
    mesh = bpy.data.meshes.new(GROUND_NAME)
    mesh.from_pydata([(-half, -half, 0.0), (half, -half, 0.0), (half, half, 0.0), (-half, half, 0.0)], [],
                     [(0, 1, 2, 3)])
    mesh.update()
    assign_shared_material(mesh)
    plane = bpy.data.objects.new(GROUND_NAME, mesh)
    plane.display.show_shadows = False  # in Workbench it would shadow what lies under it (a map, a hanging cable)
    plane.location = (float(centre[0]), float(centre[1]), height)
    rgba = np.asarray(color, dtype=np.float64).reshape(-1)
    plane.color = [*[float(c) for c in rgba[:3]], float(rgba[3]) if rgba.size > 3 else 1.0]
    plane[_GROUND_RGBA_PROPERTY] = list(plane.color)  # as asked: apply_look adapts it to the engine
    # Workbench's Attribute colour mode shows only colour attributes: the ground carries its colour as one too
    attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    attribute.data.foreach_set("color", list(plane.color) * 4)
    plane[MESH_COLORS_PROPERTY] = 0.0
    plane.is_shadow_catcher = bool(shadow_catcher)
    plane[_GROUND_CATCHER_PROPERTY] = bool(shadow_catcher)
    scene.collection.objects.link(plane)
    return plane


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
    through alpha. EEVEE: soft shadows and ray tracing, except in a draft (on software OpenGL they cost half of a
    draft's time). ``quality`` (``draft``, ``preview``, ``final``) picks the Workbench
    anti-aliasing: ``draft`` one pass with the post-process filter (FXAA), so text edges stay smooth at 1 sample,
    and no cast shadows (on software OpenGL they cost about eight times the rest of a Workbench frame).
    """
    scene = scene or bpy.context.scene
    if quality not in QUALITIES:
        raise RenderError(f"unknown quality {quality!r}; choose one of {', '.join(QUALITIES)}")
    engine = compat.engine_name(scene.render.engine)
    if scene.world is None:  # Blender draws no world black: a figure's background is the paper's white
        set_world_color(PAPER_BACKGROUND_RGB, PAPER_AMBIENT, scene=scene)
    if engine == "WORKBENCH":
        _workbench_look(scene, quality)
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
    if ground is not None and _GROUND_RGBA_PROPERTY in ground:
        *rgb, alpha = ground[_GROUND_RGBA_PROPERTY]
        gain = WORKBENCH_GROUND_GAIN if studio else 1.0
        ground.color = [*(gain * c for c in rgb), alpha]
        ground.data.color_attributes[COLOR_ATTRIBUTE].data.foreach_set("color", list(ground.color) * 4)
    if ground is not None and _GROUND_CATCHER_PROPERTY in ground:  # opaque: the same grey ground in every engine
        ground.is_shadow_catcher = bool(ground[_GROUND_CATCHER_PROPERTY]) and scene.render.film_transparent
    return scene


def _workbench_look(scene: Any, quality: str) -> None:
    shading = scene.display.shading
    translucent = _has_translucent_objects(scene)
    shading.light = "FLAT" if translucent else "STUDIO"
    # object colours alone: Workbench shows them itself (the modifiers would cost 3-4x a frame of 2000 markers)
    attribute_mode = not translucent and any(shows_attribute_colors(obj) for obj in _visible_mesh_like(scene))
    shading.color_type = "VERTEX" if attribute_mode else "OBJECT"
    if attribute_mode:
        show_object_colors(scene)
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
    return [obj for obj in scene.objects if _mesh_like(obj) and not obj.hide_render]


def _has_translucent_objects(scene: Any) -> bool:
    """Whether a visible mesh-like object of ``scene`` has (or is keyed to) an alpha below 1."""
    for obj in _visible_mesh_like(scene):
        fcurve = compat.find_fcurve(obj, "color", 3)
        if obj.color[3] < TRANSLUCENT_ALPHA or (
                fcurve is not None and any(k.co[1] < TRANSLUCENT_ALPHA for k in fcurve.keyframe_points)):
            return True
    return False


def save_blend(path: str | Path, *, compress: bool = False) -> Path:
    """Save the current file as ``path`` (``.blend`` appended when missing); returns the path written."""
    out = Path(path).expanduser().resolve()
    if out.suffix != ".blend":
        out = out.with_name(out.name + ".blend")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the folder {out.parent} for {out.name}: {exc.strerror}") from None
    flush_primitives()
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(out), check_existing=False, compress=compress)
    except RuntimeError as exc:
        raise RenderError(f"could not save {out}: {exc}") from None
    return out
