"""Planning (pure): everything that turns a session or a script call into ready arrays for the Blender layer.

Replay frames and resampling, joint animation channels, marker timelines with RViz semantics, primitive and
camera geometry, the robots a replay spawns, and :func:`plan_scene`, the one entry point that prepares a whole
scene from a source. The Blender layer only applies what is planned here.
"""
