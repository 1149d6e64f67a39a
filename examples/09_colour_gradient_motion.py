"""Paper figure: a motion shown as 9 copies of the UR5, coloured along a gradient (copies share meshes)."""

import numpy as np
from example_support import finish, resources_root

from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

clear_scene()
r = resources_root()
c = r.get_subdirectory("ur5").to_chain_numpy()

start = np.array([-1.4, -1.9, 2.0, -1.7, -1.57, 0.0])
goal = np.array([1.4, -1.0, 1.1, -1.6, -1.57, 0.0])
early, late = np.array([0.1, 0.35, 0.95]), np.array([0.95, 0.3, 0.1])

copies = []
for k, t in enumerate(np.linspace(0.0, 1.0, 9)):
    ch = ChainBlender.spawn(c, r, name=f"ur5_{k}")
    ch.set_state((1 - t) * start + t * goal)
    ch.set_all_links_plain_mesh_color((1 - t) * early + t * late)
    copies.append(ch)

finish(__file__, objects=copies, azimuth_deg=-90.0, elevation_deg=55.0)
