"""Figures (pure): a replayed run as a print-ready figure of ghosts, trails, strips and views, planned as arrays.

:mod:`.model` holds the plan's data; the planners turn a :class:`~apollo_blender_core.planning.scene_plan.ScenePlan`
and :class:`~.model.FigureOptions` into a :class:`~.model.FigurePlan` that the Blender layer applies and renders,
panel by panel, and the page layout composes into a PNG and a PDF.
"""
