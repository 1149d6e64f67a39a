"""Pooled primitives: lines, cubes, spheres, cylinders, arrows, coordinate triads, text and polyline trails.

A set of ``n`` primitives creates ``n`` objects (times the parts of one primitive: an arrow is a shaft and a head)
once; showing them over ``F`` frames adds keys, never objects. Every object of a kind links one shared unit mesh
(:mod:`apollo_blender_core.planning.primitives`) and the shared material; its pose is location + quaternion +
scale, its colour ``obj.color`` (linear RGBA, alpha included), and it is visible only where its ``hide_render`` /
``hide_viewport`` keys say so.

Two ways to drive a set:

- the paper's per-frame calls, e.g. ``BlenderLineSet(n).set_line_at_frame(start, end, frame)``: each call takes
  the next free primitive of that frame and shows it on exactly that frame;
- bulk calls taking numpy arrays, e.g. ``set_lines(starts (F, N, 3), ends (F, N, 3), frames (F,))``: primitive
  ``i`` of the set shows item ``i`` on every frame where ``visible[f, i]``; its state holds until the next given
  frame, and it is hidden before the first and after the last.

Colours are linear RGB(A) in 0..1 as Blender's colour pickers give them (convert sRGB marker colours first).

Modules: :mod:`.pool` (the shared base :class:`PrimitiveSet`), :mod:`.sets` (the mesh kinds), :mod:`.curves` (text
and trails), :mod:`.pending` (queued per-frame calls and the handlers that write them), :mod:`.keys` (merging keys).
"""

from apollo_blender_core.blender.primitives.curves import FACE_CAMERA_CONSTRAINT, BlenderTextSet, BlenderTrail
from apollo_blender_core.blender.primitives.pending import flush_primitives
from apollo_blender_core.blender.primitives.pool import (
    DEFAULT_COLOR,
    PRIMITIVE_PROPERTY,
    SLOT_PROPERTY,
    PrimitiveSet,
    unit_mesh,
)
from apollo_blender_core.blender.primitives.sets import (
    TRIAD_COLORS,
    BlenderArrowSet,
    BlenderCubeSet,
    BlenderCylinderSet,
    BlenderLineSet,
    BlenderSphereSet,
    BlenderTriadSet,
)

__all__ = [
    "DEFAULT_COLOR",
    "FACE_CAMERA_CONSTRAINT",
    "PRIMITIVE_PROPERTY",
    "SLOT_PROPERTY",
    "TRIAD_COLORS",
    "BlenderArrowSet",
    "BlenderCubeSet",
    "BlenderCylinderSet",
    "BlenderLineSet",
    "BlenderSphereSet",
    "BlenderTextSet",
    "BlenderTrail",
    "BlenderTriadSet",
    "PrimitiveSet",
    "flush_primitives",
    "unit_mesh",
]
