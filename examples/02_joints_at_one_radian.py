"""Paper figure: every joint of the UR5 at 1 rad."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)

ch.set_state([1.0] * c.dof_module.num_dofs)

finish(__file__, objects=ch)
