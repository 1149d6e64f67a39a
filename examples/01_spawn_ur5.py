"""Paper figure: spawn a UR5 from its URDD (default look: the URDF/mesh colours)."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
s = r.get_subdirectory("ur5")
c = s.to_chain_numpy()
ch = ChainBlender.spawn(c, r)

finish(__file__, objects=ch)
