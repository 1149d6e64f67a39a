"""Paper figure from a real log: the coloured depth cloud a real HRP-2 humanoid saw of a watering can (public data
of jsk-ros-pkg/jsk_recognition, BSD), replayed with default options: the cloud in its own colours, posed by the
robot's 84-frame TF tree, on a ground just under it."""

from example_support import real_log, replay_figure

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

replay_figure(__file__, real_log("jsk_watercan", "watercan.bag"))
