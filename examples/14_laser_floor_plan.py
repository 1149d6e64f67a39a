"""Paper figure from a real log: a 2-D laser robot's 368 s run through a building (public data of
salihmarangoz/robot_laser_grid_mapping, MIT), replayed with ``--decay all``: every scan stays, so the last frame
draws the floor plan, with the robot's 83 m path from TF as a trail coloured from start (blue) to end (red)."""

from example_support import real_log, replay_figure

from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.displays.model import DECAY_ALL
from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

run = real_log("laser_grid_run1", "run1_fixed.bag")
# one scan every 2 s of the run (50,000 points), each shown from its arrival on; no ground: the paper's white
replay_figure(__file__, run, display_options=DisplayOptions(decay_s=DECAY_ALL, time_stride_s=2.0), ground_z=None)
