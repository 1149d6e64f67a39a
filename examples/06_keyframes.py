"""Paper figure: keyframes at frames 1 and 50; Blender interpolates in joint space (shown: frame 25)."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)

ch.set_state([0.0, -1.5, 1.5, -1.5, -1.5, 0.0])
ch.keyframe_state(1)
ch.set_state([2.0, -0.6, 0.6, -0.9, -1.5, 1.0])
ch.keyframe_state(50)

finish(__file__, objects=ch, frame=25, frame_range=(1, 50))
