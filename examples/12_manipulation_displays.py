"""Paper figure: a manipulation scene replayed from a session: the UR5, the coloured depth cloud its head camera
sees of the table top, and the planned reach as ghosts coloured from start (blue) to goal (orange)."""

import tempfile
from pathlib import Path

from display_sessions import replay, write_tabletop_session
from example_support import finish, resources_root

from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.replay_plan import ReplayOptions
from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

ur5 = resources_root().get_subdirectory("ur5")
looks = DisplayOptions(point_size_m=0.012, trajectory_ghosts=6, image_distance_m=0.2)
with tempfile.TemporaryDirectory() as folder:
    session = write_tabletop_session(Path(folder) / "tabletop.mcap")
    result = replay(session, options=ReplayOptions(fps=10), urdd=ur5.directory, display_options=looks)

finish(__file__, frame=result.frame_end, azimuth_deg=-115.0, elevation_deg=42.0, ground=False)
