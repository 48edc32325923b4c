#!/usr/bin/env bash
# Bootstrap the workspace on a fresh Debian 12 machine: apt packages, .venv with pinned ROS 2
# Jazzy wheels and Python dependencies, voa_interfaces (and, where no ROS install provides it,
# tf2_msgs/TFMessage) built with rosidl into the venv, and
# the Python packages installed. Idempotent: every step keeps a stamp of its inputs and is
# skipped when they have not changed. Fails loudly, naming the step.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
STAMPS="$VENV/.voa-stamps"
PY="${PYTHON:-python3}"

step() { CURRENT_STEP="$1"; echo "[setup] $1"; }
trap 'echo "[setup] FAILED in step: ${CURRENT_STEP:-start}" >&2' ERR

# Hash of files (or of a literal string) identifying a step's inputs.
inputs_hash() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }
stamp_ok() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }
stamp_set() { mkdir -p "$STAMPS"; echo "$2" > "$STAMPS/$1"; }

# ---------------------------------------------------------------------------------------------
step "apt packages"
APT_PACKAGES=(
  build-essential cmake git pkg-config
  python3-venv python3-dev
  iproute2 util-linux procps
  libgl1 libegl1 libgl1-mesa-dri libosmesa6 libglu1-mesa
  libgomp1 libspatialindex-dev
)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] installing apt packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# ---------------------------------------------------------------------------------------------
step "python virtual environment"
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
h=$(inputs_hash requirements/*.txt)
if ! stamp_ok pip "$h"; then
  "$VENV/bin/python" -m pip install -q --upgrade "pip==25.3"
  "$VENV/bin/python" -m pip install -q -c requirements/constraints.txt \
    -r requirements/ros-jazzy.txt -r requirements/python.txt
  # pyrender pins PyOpenGL 3.1.0, which breaks OSMesa and MuJoCo's EGL: no dependencies.
  "$VENV/bin/python" -m pip install -q --no-deps -c requirements/constraints.txt \
    -r requirements/pyrender.txt
  stamp_set pip "$h"
fi

# ---------------------------------------------------------------------------------------------
step "fix wheel build paths in exported cmake files"
# The ROS wheels were built under /opt/python/cp311-cp311; their exported cmake files name
# that interpreter's include dirs, which cmake refuses when they do not exist.
PY_INCLUDE=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
NP_INCLUDE=$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')
mapfile -t baked < <(grep -rl --include="*.cmake" "/opt/python/cp311-cp311" "$VENV/share" 2>/dev/null || true)
if [ ${#baked[@]} -gt 0 ]; then
  sed -i \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$NP_INCLUDE#g" \
    -e "s#/opt/python/cp311-cp311/include/python3.11#$PY_INCLUDE#g" \
    "${baked[@]}"
  left=$(grep -rl --include="*.cmake" "/opt/python/cp311-cp311" "$VENV/share" 2>/dev/null | head -3 || true)
  if [ -n "$left" ]; then
    echo "[setup] unexpected wheel build paths remain in: $left" >&2
    false
  fi
fi

# ---------------------------------------------------------------------------------------------
step "build voa_interfaces (rosidl)"
IF_SRC="$ROOT/ros2_ws/src/voa_interfaces"
h=$(inputs_hash "$IF_SRC"/CMakeLists.txt "$IF_SRC"/package.xml "$IF_SRC"/msg/* "$IF_SRC"/srv/* \
    "$STAMPS/pip")
if ! stamp_ok interfaces "$h" || ! "$VENV/bin/python" -c "import voa_interfaces.msg" 2>/dev/null; then
  BUILD="$ROOT/build/voa_interfaces"
  rm -rf "$BUILD"; mkdir -p "$ROOT/build"
  (
    export VIRTUAL_ENV="$VENV" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
    export PATH="$VENV/bin:$PATH"
    cmake -S "$IF_SRC" -B "$BUILD" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
      -DPython3_EXECUTABLE="$VENV/bin/python" -DCMAKE_BUILD_TYPE=Release >"$BUILD.log" 2>&1 \
      && cmake --build "$BUILD" -j"$(nproc)" >>"$BUILD.log" 2>&1 \
      && cmake --install "$BUILD" >>"$BUILD.log" 2>&1
  ) || { tail -40 "$BUILD.log" >&2; false; }
  "$VENV/bin/python" -c "import voa_interfaces.msg, voa_interfaces.srv"
  stamp_set interfaces "$h"
fi

# ---------------------------------------------------------------------------------------------
step "build tf2_msgs/TFMessage (rosidl, this environment only)"
# tf2_msgs is not on PyPI. The nodes publish TF with plain rclpy publishers of
# tf2_msgs/msg/TFMessage, so this machine builds that one message from its one-line definition.
# The type hash depends only on the definition, so the build interoperates with real TF tools.
# A lab PC with ROS 2 installed already has tf2_msgs: never shadow it (skip when it imports
# without this venv's own build).
TF_BUILD="$ROOT/build/tf2_msgs"
TF_SRC="$TF_BUILD/src"
TF_DEF='geometry_msgs/TransformStamped[] transforms'
h=$(inputs_hash - <<<"$TF_DEF $(inputs_hash "$STAMPS/pip")")
tf_ours="$VENV/share/tf2_msgs/.voa-built"
if [ ! -f "$tf_ours" ] && "$VENV/bin/python" -c "import tf2_msgs.msg" 2>/dev/null; then
  echo "[setup] tf2_msgs already installed (system ROS): not building it"
elif ! stamp_ok tf2_msgs "$h" || ! "$VENV/bin/python" -c "import tf2_msgs.msg" 2>/dev/null; then
  rm -rf "$TF_BUILD"; mkdir -p "$TF_SRC/msg"
  echo "$TF_DEF" > "$TF_SRC/msg/TFMessage.msg"
  cat > "$TF_SRC/CMakeLists.txt" <<'CMAKE'
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
CMAKE
  cat > "$TF_SRC/package.xml" <<'XML'
<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>tf2_msgs/msg/TFMessage only, built locally because tf2_msgs is not on PyPI.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
XML
  (
    export VIRTUAL_ENV="$VENV" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
    export PATH="$VENV/bin:$PATH"
    cmake -S "$TF_SRC" -B "$TF_BUILD/cmake" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
      -DPython3_EXECUTABLE="$VENV/bin/python" -DCMAKE_BUILD_TYPE=Release >"$TF_BUILD.log" 2>&1 \
      && cmake --build "$TF_BUILD/cmake" -j"$(nproc)" >>"$TF_BUILD.log" 2>&1 \
      && cmake --install "$TF_BUILD/cmake" >>"$TF_BUILD.log" 2>&1
  ) || { tail -40 "$TF_BUILD.log" >&2; false; }
  "$VENV/bin/python" -c "from tf2_msgs.msg import TFMessage"
  touch "$tf_ours"
  stamp_set tf2_msgs "$h"
fi

# ---------------------------------------------------------------------------------------------
step "ROS launch (optional: launch, launch_ros, composition_interfaces; not on PyPI)"
# The lab rehearsal (tests/test_lab_rehearsal.py) runs lab.launch.py under the real launch
# system, which is neither on PyPI nor in Debian bookworm, and whose sources this repository
# does not carry. VOA_ROS2_LAUNCH_SRC may name a folder outside the repository holding the
# Jazzy sources of launch/, launch_ros/ and composition_interfaces/ (ros2/launch,
# ros2/launch_ros, ros2/rcl_interfaces); they are installed into the venv from there. A lab
# PC's apt ROS 2 has them already: never shadow it. Without either, the rehearsal is skipped.
LR_SRC="${VOA_ROS2_LAUNCH_SRC:-}"
LR_BUILD="$ROOT/build/composition_interfaces"
lr_ours="$VENV/share/composition_interfaces/.voa-built"
if [ ! -f "$lr_ours" ] && "$VENV/bin/python" -c "import launch_ros.actions" 2>/dev/null; then
  echo "[setup] launch_ros already installed (system ROS)"
elif [ -z "$LR_SRC" ]; then
  if ! "$VENV/bin/python" -c "import launch_ros.actions" 2>/dev/null; then
    echo "[setup] launch_ros not installed (set VOA_ROS2_LAUNCH_SRC to install it): the lab rehearsal test will be skipped"
  fi
else
  h=$(inputs_hash "$LR_SRC"/launch/setup.py "$LR_SRC"/launch_ros/setup.py \
      "$LR_SRC"/composition_interfaces/srv/* "$STAMPS/pip")
  if ! stamp_ok ros_launch "$h" || ! "$VENV/bin/python" -c "import launch_ros.actions" 2>/dev/null; then
    rm -rf "$LR_BUILD"; mkdir -p "$ROOT/build"
    (
      export VIRTUAL_ENV="$VENV" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
      export PATH="$VENV/bin:$PATH"
      cmake -S "$LR_SRC/composition_interfaces" -B "$LR_BUILD" -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" -DCMAKE_BUILD_TYPE=Release \
        >"$LR_BUILD.log" 2>&1 \
        && cmake --build "$LR_BUILD" -j"$(nproc)" >>"$LR_BUILD.log" 2>&1 \
        && cmake --install "$LR_BUILD" >>"$LR_BUILD.log" 2>&1
    ) || { tail -40 "$LR_BUILD.log" >&2; false; }
    touch "$lr_ours"
    # A copy, so the build artefacts (build/, *.egg-info) stay out of the source folder.
    rm -rf "$ROOT/build/ros2_launch_src"; mkdir -p "$ROOT/build/ros2_launch_src"
    cp -r "$LR_SRC/launch" "$LR_SRC/launch_ros" "$ROOT/build/ros2_launch_src/"
    "$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation \
      "$ROOT/build/ros2_launch_src/launch" "$ROOT/build/ros2_launch_src/launch_ros"
    "$VENV/bin/python" -c "import launch, launch_ros.actions, composition_interfaces.srv"
    stamp_set ros_launch "$h"
  fi
fi

# The lab rehearsal builds the workspace with colcon inside its network namespace: the colcon
# tool set must be in place before (pip cannot fetch there).
if "$VENV/bin/python" -c "import launch_ros.actions" 2>/dev/null; then
  bash "$ROOT/scripts/colcon_build.sh" tools >/dev/null
fi

# ---------------------------------------------------------------------------------------------
step "install workspace python packages"
PKGS=(voa_core voa_drivers voa_ros_common voa_recording voa_helper voa_actor voa_sim_bridge voa_trials voa_bringup)
h=$(inputs_hash ros2_ws/src/*/setup.py ros2_ws/src/*/setup.cfg \
    "$STAMPS/pip")
if ! stamp_ok packages "$h"; then
  args=()
  for p in "${PKGS[@]}"; do args+=(-e "ros2_ws/src/$p"); done
  "$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation "${args[@]}"
  stamp_set packages "$h"
fi

step "check"
"$VENV/bin/python" - <<'EOF'
import importlib
for name in ("rclpy", "voa_interfaces.msg", "tf2_msgs.msg", "voa_core", "voa_helper", "voa_actor",
             "voa_sim_bridge", "voa_trials", "voa_bringup", "voa_drivers", "voa_ros_common", "voa_recording", "mujoco", "trimesh", "embreex", "cv2"):
    importlib.import_module(name)
EOF
echo "[setup] ok"
