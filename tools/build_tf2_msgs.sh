#!/usr/bin/env bash
# Build tf2_msgs (absent from PyPI) into a venv that holds the ROS 2 Kilted wheels.
#
#   bash tools/build_tf2_msgs.sh [VENV]        (default: .venv)
#
# tf2_msgs/TFMessage is one line (`geometry_msgs/TransformStamped[] transforms`); we generate its C, C++ and
# Python type support with the rosidl/ament wheels from PyPI (requirements/rosidl.txt), cmake and a C compiler,
# and install it into the venv prefix, where rclpy finds the other message packages. Takes ~40 s once; instant
# when `import tf2_msgs.msg` already works. A failed build prints a warning and exits 0: everything else still
# works, and the recorder then skips /tf with a warning (the TF tests fail loudly under CI=true).
set -uo pipefail

HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(dirname "$HERE")"
VENV="$(cd "${1:-$ROOT/.venv}" 2>/dev/null && pwd)" || { echo "warning: tf2_msgs: no venv at ${1:-.venv}; skipped"; exit 0; }
PY="$VENV/bin/python"

warn() {
    echo "warning: tf2_msgs could not be built ($1); the recorder will not record /tf and /tf_static." >&2
    echo "warning: fix the cause and rerun: bash tools/build_tf2_msgs.sh $VENV" >&2
    exit 0
}

if "$PY" -c "import tf2_msgs.msg" >/dev/null 2>&1; then
    echo "tf2_msgs: already importable in $VENV"
    exit 0
fi
command -v cmake >/dev/null || warn "cmake not found: apt-get install cmake"
command -v cc >/dev/null || command -v gcc >/dev/null || warn "no C compiler: apt-get install build-essential"
command -v c++ >/dev/null || command -v g++ >/dev/null || warn "no C++ compiler: apt-get install g++"

echo "tf2_msgs: installing the rosidl generators (requirements/rosidl.txt)"
"$VENV/bin/pip" install --quiet --disable-pip-version-check --no-input -r "$ROOT/requirements/rosidl.txt" \
    || warn "pip could not install requirements/rosidl.txt"

# The wheels' exported CMake files name the Python and numpy headers of the machine that built them
# (/opt/python/cp311-cp311/...). Point them at this venv's interpreter and numpy before configuring.
PY_INCLUDE="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')" || warn "python include dir"
NP_INCLUDE="$("$PY" -c 'import numpy; print(numpy.get_include())')" || warn "numpy is not importable"
[ -f "$PY_INCLUDE/Python.h" ] || warn "Python.h missing in $PY_INCLUDE: install the python3.11 headers (python3.11-dev)"
STALE_CMAKE="$(grep -rl "/opt/python/cp311-cp311" "$VENV/share" --include='*.cmake' 2>/dev/null || true)"
if [ -n "$STALE_CMAKE" ]; then
    echo "$STALE_CMAKE" | tr '\n' '\0' | xargs -0 -r sed -i \
        -e "s#/opt/python/cp311-cp311/include/python3.11#$PY_INCLUDE#g" \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$NP_INCLUDE#g" \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/core/include#$NP_INCLUDE#g" \
        || warn "could not rewrite the wheels' CMake include paths"
fi

WORK="$(mktemp -d -t apollo_tf2_msgs_XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
SRC="$WORK/src/tf2_msgs"
mkdir -p "$SRC/msg" "$WORK/build"

cat >"$SRC/msg/TFMessage.msg" <<'EOF'
geometry_msgs/TransformStamped[] transforms
EOF

cat >"$SRC/package.xml" <<'EOF'
<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.42.0</version>
  <description>TFMessage, generated locally by apollo_blender because tf2_msgs has no PyPI wheel.</description>
  <maintainer email="apollo-blender@users.noreply.github.com">apollo_blender maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
EOF

cat >"$SRC/CMakeLists.txt" <<'EOF'
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
EOF

echo "tf2_msgs: generating and compiling into $VENV (about a minute)"
export PATH="$VENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export LD_LIBRARY_PATH="$VENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
LOG="$WORK/build.log"
JOBS="$(nproc 2>/dev/null || echo 2)"
{
    cmake -S "$SRC" -B "$WORK/build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DPython3_EXECUTABLE="$PY" -DPython3_FIND_VIRTUALENV=ONLY -DBUILD_TESTING=OFF \
        && cmake --build "$WORK/build" -j "$JOBS" \
        && cmake --install "$WORK/build"
} >"$LOG" 2>&1 || { tail -n 30 "$LOG" >&2; warn "cmake build failed (log above)"; }

"$PY" -c "import tf2_msgs.msg as m; m.TFMessage()" >/dev/null 2>&1 || { tail -n 30 "$LOG" >&2; warn "built, but 'import tf2_msgs.msg' still fails"; }
echo "tf2_msgs: built and installed into $VENV"
