"""Paper figure: a transparent box beside the UR5, drawn with a pooled BlenderCubeSet."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)
ch.set_state([0.0, -1.2, 1.4, -0.4, 1.2, 0.0])
ch.keyframe_state(1)

cube_set = BlenderCubeSet(10)
# centre (m), roll-pitch-yaw (rad), edge lengths (m), frame
cube_set.set_cube_at_frame([0.45, 0.35, 0.15], [0.0, 0.0, 0.4], [0.3, 0.2, 0.3], 1, color=(0.1, 0.7, 0.3), alpha=0.5)

finish(__file__, frame=1)
