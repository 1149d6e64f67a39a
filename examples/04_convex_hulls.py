"""Paper figure: the UR5's convex hulls over its (hidden) plain meshes."""

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)
ch.set_state([0.0, -1.2, 1.4, -0.4, 1.2, 0.0])

ch.set_plain_meshes_visibility(False)
ch.set_convex_hull_meshes_visibility(True)
ch.set_all_links_convex_hull_mesh_color((0.95, 0.55, 0.1))
ch.set_all_links_convex_hull_mesh_alpha(0.8)

finish(__file__, objects=ch)
