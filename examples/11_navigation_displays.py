"""Paper figure: a navigation run replayed from a session: the map, the laser scan (by intensity), the planned
path, the goal and the odometry trail of a TurtleBot3 driving from one room into the next."""

import tempfile
from pathlib import Path

from display_sessions import replay, write_navigation_session
from example_support import finish

from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.replay_plan import ReplayOptions
from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

looks = DisplayOptions(topic_overrides={
    "/scan": {"point_size_m": 0.06},
    "/plan": {"line_width_m": 0.04},
    "/odom": {"arrow_scale": 0.3, "odometry_position_tolerance_m": 0.35, "flat_color": (0.95, 0.45, 0.05)},
    "/goal_pose": {"arrow_scale": 0.4, "flat_color": (0.85, 0.1, 0.1)},
})
with tempfile.TemporaryDirectory() as folder:
    run = write_navigation_session(Path(folder) / "navigation.mcap")
    result = replay(run.session, options=ReplayOptions(fps=10), display_options=looks)

finish(__file__, objects=result.built.display_collections["/map"], frame=result.frame_end, azimuth_deg=-75.0,
       elevation_deg=58.0, ground=False)
