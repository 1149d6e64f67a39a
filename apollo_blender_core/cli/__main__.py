"""``python -m apollo_blender_core.cli``: runs the ``apollo-blender`` command."""

import sys

from apollo_blender_core.cli import main

sys.exit(main())
