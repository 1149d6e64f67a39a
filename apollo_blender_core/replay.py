"""A replay in one call, above both layers: plan the scene from a source (pure), then apply it in Blender.

:func:`replay_to_scene` is :func:`~apollo_blender_core.planning.scene_plan.plan_scene` followed by
:func:`~apollo_blender_core.blender.replay_scene.apply_scene_plan`; it needs ``bpy`` (Blender or the bpy module).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING

from apollo_blender_core.planning.replay_plan import ReplayOptions
from apollo_blender_core.planning.scene_plan import ScenePlanning, plan_scene

if TYPE_CHECKING:
    from typing import Unpack

    from apollo_blender_core.blender.replay_scene import ReplayResult

__all__ = ["ReplayOptions", "ScenePlanning", "replay_to_scene"]


def replay_to_scene(source: str | os.PathLike[str], options: ReplayOptions | None = None, *, new_file: bool = True,
                    stage: Callable[[str], object] | None = None, **planning: Unpack[ScenePlanning]) -> ReplayResult:
    """Read ``source``, plan its scene and build it (in a fresh empty file unless ``new_file=False``).

    ``options`` and the keyword arguments in ``planning`` (:class:`~apollo_blender_core.planning.scene_plan.
    ScenePlanning`: ``urdf``, ``urdd``, ``package_paths``, ``hulls``, ``decomposition``, ``cache_dir``, ``camera``,
    ``look``, ...) go to ``plan_scene``; ``stage(name)`` is called as each stage of both steps starts. Returns the
    :class:`~apollo_blender_core.blender.replay_scene.ReplayResult` (the Blender layer, and bpy, load on the first
    call).
    """
    from apollo_blender_core.blender.replay_scene import apply_scene_plan

    plan = plan_scene(source, options, stage=stage, **planning)
    return apply_scene_plan(plan, new_file=new_file, stage=stage)
