"""Paper figure: a line from the UR5's base to a point, drawn with a pooled BlenderLineSet."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)
ch.set_state([0.0, -1.2, 1.4, -0.4, 1.2, 0.0])
ch.keyframe_state(1)

line_set = BlenderLineSet(10)
line_set.set_line_at_frame([0.0, 0.0, 0.0], [0.6, 0.4, 0.5], 1, radius=0.01, color=(0.9, 0.1, 0.1, 1.0))

finish(__file__, frame=1)
