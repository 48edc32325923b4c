#!/usr/bin/env bash
# Bootstrap the workspace on a fresh Debian 12 machine: apt packages, .venv with pinned ROS 2
# Jazzy wheels and Python dependencies, voa_interfaces built with rosidl into the venv, and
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
step "install workspace python packages"
PKGS=(voa_core voa_drivers voa_ros_common voa_recording voa_helper voa_actor voa_sim_bridge voa_bringup)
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
for name in ("rclpy", "voa_interfaces.msg", "voa_core", "voa_helper", "voa_actor",
             "voa_sim_bridge", "voa_bringup", "voa_drivers", "voa_ros_common", "voa_recording", "mujoco", "trimesh", "embreex", "cv2"):
    importlib.import_module(name)
EOF
echo "[setup] ok"
