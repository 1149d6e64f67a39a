"""Paper figure: the robot's head camera replayed from a session: the scene rendered through the camera that its
CameraInfo defines (left: the coloured depth cloud, drawn by Blender) beside the image the camera recorded."""

import tempfile
from pathlib import Path

from display_sessions import finish_beside, replay, write_tabletop_session
from example_support import resources_root

from apollo_blender_core.planning.displays import DisplayOptions
from apollo_blender_core.planning.replay_plan import ReplayOptions
from apollo_blender_core.prelude import *
from apollo_blender_core.prelude_bpy import *

ur5 = resources_root().get_subdirectory("ur5")
looks = DisplayOptions(point_size_m=0.008)
with tempfile.TemporaryDirectory() as folder:
    session = write_tabletop_session(Path(folder) / "tabletop.mcap", plan=False)
    result = replay(session, options=ReplayOptions(fps=10), urdd=ur5.directory, display_options=looks)

camera = result.built.display_collections["/camera/color/camera_info"].objects[0]
images = next(track for track in result.displays if track.topic == "/camera/color/image_raw")
finish_beside(__file__, camera, images.geometry.versions[-1].rgba,
              hide=result.built.display_collections["/camera/color/image_raw"], frame=result.frame_end)
