#!/usr/bin/env bash
# Build tf2_msgs (absent from PyPI) into the given venv. Filled in by the recorder work; see PLATFORM.md.
set -euo pipefail
echo "tf2_msgs: build not implemented yet; the recorder records TF only when tf2_msgs is importable"
