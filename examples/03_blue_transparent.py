"""Paper figure: the UR5 in blue at alpha 0.25."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)
ch.set_state([0.0, -1.2, 1.4, -0.4, 1.2, 0.0])

ch.set_all_links_plain_mesh_color((0.05, 0.25, 0.9))
ch.set_all_links_plain_mesh_alpha(0.25)

finish(__file__, objects=ch)
