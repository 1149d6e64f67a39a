"""Apply a planned figure to a replayed scene, show one of its panels, render them all.

:func:`apply_figure_plan` takes the :class:`~apollo_blender_core.blender.replay_scene.ReplayResult` of the
figure's replay and its :class:`~apollo_blender_core.planning.figure.model.FigurePlan`, and adds to the scene:

- the collection ``figure`` holding one collection per ghost, ``figure/ghost/<k>`` (``k``: the ghost's index in
  ``plan.ghosts``), of static mesh objects that **share the mesh datablocks** of the replayed robot (a copy costs
  objects, not geometry), each placed directly at its link's ``T_world_link`` (times the mesh's offset from its
  link, identity for robots spawned by :class:`~apollo_blender_core.blender.robot_objects.ChainBlender`) and
  carrying the custom properties ``apollo_robot``, ``apollo_link`` and ``apollo_time_s``. A ghost's colour and
  alpha live on its objects (:mod:`.materials`): the robot's own colours when the ghost has none; a translucent
  ghost is marked to fade (``apollo_fade``), which Workbench draws opaque, mixed with the background by its alpha,
  and EEVEE and Cycles translucent. A link that a later ghost shows at the same pose (within a quarter pixel) in
  the same panels is hidden (:func:`~apollo_blender_core.planning.figure.overlap.covered_links`), so static links
  are drawn once, in the latest colour; an earlier ghost's surfaces are inset a fraction of a millimetre per
  later ghost in its panels (:func:`~apollo_blender_core.planning.figure.overlap.inset_steps`, a Displace
  modifier), so where a turning link keeps part of its surface in place the later copy shows and the two never
  flicker; in Workbench only the latest ghost (the one not inset) casts a shadow;
- one camera per planned camera, ``figure/camera/<name>``;
- the animated robots hidden (their collections hidden in renders and the viewport): only the ghosts show them;
- on every object of the trail tracks the plan draws, ``apollo_trail = <frame>``; trail tracks it does not draw are
  hidden, as are the displays the plan leaves out (``hidden_displays``);
- the scene custom property ``apollo_figure_panels``: the panels as JSON (per panel its frame, time, camera
  object, ghost collections shown, resolution, label and caption), so that a saved ``.blend`` alone is enough to
  render any panel: :func:`show_panel` reads it, :func:`render_panel` renders one, :func:`render_panels` them
  all.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from mathutils import Matrix

from apollo_blender_core.blender import materials
from apollo_blender_core.blender.displays.lines import TRAIL_PROPERTY
from apollo_blender_core.blender.robot_objects import LINK_PROPERTY, ROBOT_PROPERTY
from apollo_blender_core.blender.scene import place_camera, retarget_face_camera
from apollo_blender_core.errors import RenderError, ReplayError
from apollo_blender_core.planning.figure.model import FigureCamera, FigurePlan, Ghost
from apollo_blender_core.planning.figure.overlap import INSET_M, covered_links, inset_steps, pose_tolerances
from apollo_blender_core.planning.picture import SENSOR_MM
from apollo_blender_core.planning.trails import TRAIL_PREFIX

FIGURE_COLLECTION = "figure"
GHOST_PREFIX = "figure/ghost/"
CAMERA_PREFIX = "figure/camera/"
TIME_PROPERTY = "apollo_time_s"
"""Custom property of a ghost's objects: the instant it shows, seconds from the start of the replay span."""
PANELS_PROPERTY = "apollo_figure_panels"
"""Scene custom property: the panels as a JSON list of :class:`PanelSpec`."""
COVERED_PROPERTY = "apollo_covered"
"""Custom property of a ghost object hidden because a later ghost draws the same link at the same pose (1)."""
INSET_MODIFIER = "apollo_ghost_inset"
"""The Displace modifier that moves an earlier ghost's surfaces inwards along their normals (its mesh stays shared)."""


@dataclass(frozen=True)
class PanelSpec:
    """What one panel renders, as stored in the scene (``apollo_figure_panels``): the scene at ``frame`` (its time
    ``time_s``) through the camera object ``camera``, showing the ghost collections ``ghosts``, at ``resolution``
    ``(width, height)``; ``label`` and ``caption`` the page's text under it."""

    frame: int
    time_s: float
    camera: str
    ghosts: tuple[str, ...]
    resolution: tuple[int, int]
    label: str = ""
    caption: str = ""


@dataclass
class FigureScene:
    """What :func:`apply_figure_plan` made: the ``figure`` collection, one collection per ghost (in
    ``plan.ghosts`` order), the camera objects by camera name, the trail objects by frame, the panels."""

    scene: Any
    collection: Any
    ghost_collections: list[Any] = field(default_factory=list)
    cameras: dict[str, Any] = field(default_factory=dict)
    trail_objects: dict[str, list[Any]] = field(default_factory=dict)
    panels: list[PanelSpec] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def apply_figure_plan(result: Any, plan: FigurePlan) -> FigureScene:
    """Add ``plan``'s ghosts, cameras and panels to the replayed scene of ``result`` (see the module's docstring)
    and show its first panel.

    Args:
        result: the :class:`~apollo_blender_core.blender.replay_scene.ReplayResult` of the replay the plan was made
            from.
        plan: from :func:`~apollo_blender_core.planning.figure.plan.plan_figure`.

    Raises:
        ReplayError: a ghost of a robot the replay does not have, a panel naming a camera the plan lacks, or a
            figure without panels.
    """
    if not plan.panels:
        raise ReplayError("the figure plan has no panels; plan at least one instant or view")
    scene = result.scene
    root = bpy.data.collections.new(FIGURE_COLLECTION)
    scene.collection.children.link(root)
    figure = FigureScene(scene=scene, collection=root)
    robots = list(result.built.robots)
    sources = [_link_meshes(robot) for robot in robots]
    overlaps = zip(plan.ghosts, covered_links(plan.ghosts, tolerance=pose_tolerances(plan)), inset_steps(plan.ghosts),
                   strict=True)
    for k, (ghost, covered, steps) in enumerate(overlaps):
        if not 0 <= ghost.robot < len(robots):
            raise ReplayError(f"ghost {k} shows robot {ghost.robot}, but the replay has {len(robots)} robots")
        collection = bpy.data.collections.new(f"{GHOST_PREFIX}{k}")
        root.children.link(collection)
        figure.ghost_collections.append(collection)
        if robots[ghost.robot] is None:
            figure.problems.append(f"ghost {k}: robot {ghost.name!r} was not spawned; its ghost is empty")
            continue
        _add_ghost(ghost, sources[ghost.robot], collection, covered, steps * INSET_M)
    for collection in result.built.robot_collections:
        collection.hide_render = collection.hide_viewport = True
    figure.trail_objects = _mark_trails(result.built.display_collections, plan.trails, figure.problems)
    for topic in plan.hidden_displays:
        collection = result.built.display_collections.get(topic)
        if collection is not None:
            collection.hide_render = collection.hide_viewport = True
    for camera in plan.cameras:
        figure.cameras[camera.name] = _add_camera(camera, root)
    figure.panels = _panel_specs(plan, figure)
    scene[PANELS_PROPERTY] = json.dumps([asdict(spec) for spec in figure.panels])
    show_panel(scene, 0)
    return figure


def _link_meshes(robot: Any) -> dict[str, list[Any]]:
    """The mesh objects a replayed robot shows, by link name (whatever style it was spawned with)."""
    meshes: dict[str, list[Any]] = {}
    if robot is None:
        return meshes
    for obj in robot.collection.all_objects:
        if obj.type == "MESH" and LINK_PROPERTY in obj and not obj.hide_render:
            meshes.setdefault(str(obj[LINK_PROPERTY]), []).append(obj)
    return meshes


def _add_ghost(ghost: Ghost, sources: dict[str, list[Any]], collection: Any, covered: frozenset[str],
               inset_m: float) -> None:
    poses = np.asarray(ghost.T_world_link, dtype=np.float64).reshape(len(ghost.links), 4, 4)
    for link, T_world_link in zip(ghost.links, poses, strict=True):
        for source in sources.get(link, []):
            obj = bpy.data.objects.new(f"{collection.name}:{source.name.split(':', 1)[-1]}", source.data)
            collection.objects.link(obj)
            obj.rotation_mode = "QUATERNION"
            T_link_mesh = np.array(source.matrix_local, dtype=np.float64)
            obj.matrix_world = Matrix((T_world_link @ T_link_mesh).tolist())
            obj[ROBOT_PROPERTY] = ghost.name
            obj[LINK_PROPERTY] = link
            obj[TIME_PROPERTY] = float(ghost.time_s)
            if ghost.color is None:  # the robot's own look: its object colour, or its mesh's colours
                obj.color = list(source.color)
                obj[materials.MESH_COLORS_PROPERTY] = float(source.get(materials.MESH_COLORS_PROPERTY, 0.0))
            else:
                materials.set_object_color(obj, np.asarray(ghost.color, dtype=np.float64).reshape(-1)[:3])
            materials.set_object_alpha(obj, float(ghost.alpha))
            if ghost.alpha < 1.0:
                materials.set_object_fade(obj)
            if link in covered:
                obj[COVERED_PROPERTY] = 1
                obj.hide_render = obj.hide_viewport = True
            elif inset_m > 0:
                inset = obj.modifiers.new(INSET_MODIFIER, "DISPLACE")
                inset.direction = "NORMAL"
                inset.mid_level = 0.0
                inset.strength = -float(inset_m)
            # Workbench: only the latest ghost of its panels casts a shadow (on software OpenGL every caster costs
            # a shadow pass: six ghosts took four times as long as one, and their shadows overlap on the ground)
            obj.display.show_shadows = inset_m == 0


def _mark_trails(display_collections: dict[str, Any], drawn: Sequence[str],
                 problems: list[str]) -> dict[str, list[Any]]:
    """``apollo_trail = <frame>`` on the objects of the drawn trail tracks (named by frame or by ``trail/<frame>``);
    the other trail tracks' collections are hidden."""
    wanted = {name[len(TRAIL_PREFIX):] if name.startswith(TRAIL_PREFIX) else name for name in drawn}
    marked: dict[str, list[Any]] = {}
    for topic, collection in display_collections.items():
        if not topic.startswith(TRAIL_PREFIX):
            continue
        frame = topic[len(TRAIL_PREFIX):]
        if frame not in wanted:
            collection.hide_render = collection.hide_viewport = True
            continue
        objects = list(collection.all_objects)
        for obj in objects:
            obj[TRAIL_PROPERTY] = frame
        marked[frame] = objects
    problems.extend(f"trail {name!r}: the replay drew no trail of it" for name in sorted(wanted - set(marked)))
    return marked


def _add_camera(camera: FigureCamera, collection: Any) -> Any:
    name = f"{CAMERA_PREFIX}{camera.name}"
    data = bpy.data.cameras.new(name)
    data.sensor_fit = "AUTO"
    data.sensor_width = SENSOR_MM
    data.lens = float(camera.lens_mm)
    obj = bpy.data.objects.new(name, data)
    collection.objects.link(obj)
    place_camera(obj, camera.placement)
    if camera.orthographic:  # the planned placement stands in front of everything already: only the projection
        data.type = "ORTHO"
        data.ortho_scale = float(camera.placement.ortho_scale)
    return obj


def _panel_specs(plan: FigurePlan, figure: FigureScene) -> list[PanelSpec]:
    specs = []
    width, height = (int(v) for v in plan.layout.panel_px)
    for index, panel in enumerate(plan.panels):
        camera = figure.cameras.get(panel.camera)
        if camera is None:
            raise ReplayError(f"panel {index} looks through camera {panel.camera!r}, which the figure plan does not "
                              f"have (cameras: {sorted(figure.cameras)})")
        ghosts = tuple(collection.name for ghost, collection in zip(plan.ghosts, figure.ghost_collections,
                                                                    strict=True) if index in ghost.panels)
        specs.append(PanelSpec(int(panel.frame), float(panel.time_s), camera.name, ghosts, (width, height),
                               panel.label, panel.caption))
    return specs


def panel_specs(scene: Any) -> list[PanelSpec]:
    """The panels stored in ``scene`` by :func:`apply_figure_plan` (a reloaded ``.blend`` has them too).

    Raises:
        RenderError: the scene holds no figure.
    """
    raw = scene.get(PANELS_PROPERTY)
    if raw is None:
        raise RenderError(f"scene {scene.name!r} holds no figure (no {PANELS_PROPERTY!r} property); make it with "
                          f"`apollo-blender figure ... -o SCENE.blend`")
    return [PanelSpec(int(p["frame"]), float(p["time_s"]), str(p["camera"]), tuple(p["ghosts"]),
                      (int(p["resolution"][0]), int(p["resolution"][1])), str(p.get("label", "")),
                      str(p.get("caption", ""))) for p in json.loads(str(raw))]


def show_panel(scene: Any, index: int) -> PanelSpec:
    """Set ``scene`` up to render panel ``index``: its frame, camera and resolution, and only its ghosts shown
    (in renders and the viewport); returns the panel.

    Raises:
        RenderError: no figure in the scene, ``index`` out of range, or a camera or ghost collection missing.
    """
    specs = panel_specs(scene)
    if not 0 <= index < len(specs):
        raise RenderError(f"the figure has {len(specs)} panels; panel {index} is outside 0..{len(specs) - 1}")
    spec = specs[index]
    camera = bpy.data.objects.get(spec.camera)
    if camera is None or camera.type != "CAMERA":
        raise RenderError(f"panel {index}: no camera object {spec.camera!r} in the scene")
    shown = set(spec.ghosts)
    root = bpy.data.collections.get(FIGURE_COLLECTION)
    ghosts = {c.name: c for c in (root.children if root is not None else []) if c.name.startswith(GHOST_PREFIX)}
    missing = sorted(shown - set(ghosts))
    if missing:
        raise RenderError(f"panel {index}: the scene has no ghost collection {missing[0]!r}")
    for name, collection in ghosts.items():
        collection.hide_render = collection.hide_viewport = name not in shown
    scene.camera = camera
    retarget_face_camera(camera)
    scene.render.resolution_x, scene.render.resolution_y = spec.resolution
    scene.render.resolution_percentage = 100
    scene.frame_set(spec.frame)
    return spec


def render_panel(scene: Any, index: int, path: str | Path, *, engine: str = "WORKBENCH", samples: int | None = None,
                 quality: str = "preview", transparent: bool = False, progress: bool = False) -> Path:
    """Show panel ``index`` (:func:`show_panel`) and render it to the PNG ``path`` at its resolution; returns the
    file. ``engine``, ``samples``, ``quality`` and ``transparent`` as
    :func:`~apollo_blender_core.blender.render.render_still` takes them. A render worker given the saved ``.blend``
    needs nothing else."""
    from apollo_blender_core.blender.render import render_still

    spec = show_panel(scene, index)
    return render_still(path, frame=spec.frame, engine=engine, resolution=spec.resolution, samples=samples,
                        transparent=transparent, quality=quality, progress=progress, scene=scene)


def render_panels(scene: Any, out_dir: str | Path, *, engine: str = "WORKBENCH", samples: int | None = None,
                  quality: str = "preview", transparent: bool = False, stem: str = "panel",
                  progress: bool = False) -> list[Path]:
    """Render every panel of the figure in ``scene`` (:func:`render_panel`) to ``out_dir/<stem>_<index>.png``
    (index from 0, two digits); returns the files in panel order."""
    return [render_panel(scene, index, Path(out_dir) / f"{stem}_{index:02d}.png", engine=engine, samples=samples,
                         quality=quality, transparent=transparent, progress=progress)
            for index in range(len(panel_specs(scene)))]
