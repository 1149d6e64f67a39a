import sys

from apollo_blender_core.cli import main

sys.exit(main())
