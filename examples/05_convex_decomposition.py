"""Paper figure: the UR5's convex decomposition, one colour per piece."""

import colorsys

from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()
ch = ChainBlender.spawn(c, r)
ch.set_state([0.0, -1.2, 1.4, -0.4, 1.2, 0.0])

ch.set_plain_meshes_visibility(False)
ch.set_convex_decomposition_meshes_visibility(True)
pieces = ch.mesh_objects("convex_decomposition")
for k, piece in enumerate(pieces):
    # golden-ratio hue steps: neighbouring pieces get clearly different colours
    set_object_color(piece, colorsys.hsv_to_rgb((0.61803 * k) % 1.0, 0.65, 0.95))

finish(__file__, objects=ch)
