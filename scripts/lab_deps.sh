#!/usr/bin/env bash
# Dependencies of the workspace on a machine with an apt ROS 2 Jazzy (a lab PC, the ros:jazzy
# Docker image): rosdep installs every apt key of ros2_ws/src/*/package.xml; the packages rosdep
# cannot take from apt (requirements/lab-pip.txt: pip keys and packages with no rosdep key) go
# into a venv created with --system-site-packages, so the apt ROS and python3-* packages stay
# visible and nothing is pip-installed over them.
#
#   source /opt/ros/jazzy/setup.bash && scripts/lab_deps.sh [VENV]     (default ~/voa_venv)
#
# Needs the ROS apt repository and rosdep (sudo rosdep init; rosdep update): CI machines have
# neither, so CI runs only the build that follows (scripts/colcon_build.sh).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${1:-$HOME/voa_venv}"
SRC="$ROOT/ros2_ws/src"
[ "${ROS_DISTRO:-}" = jazzy ] || { echo "source /opt/ros/jazzy/setup.bash first" >&2; exit 1; }

# 1. apt keys. The pip keys are skipped here: they go into the venv (step 2) at this project's
#    pinned versions, resolved against the apt packages installed now (numpy, scipy, ...).
mapfile -t pip_keys < <(grep -ho '<[a-z_]*depend>python3-[a-z0-9.-]*-pip<' "$SRC"/*/package.xml \
  | sed -e 's/<[a-z_]*depend>//' -e 's/<$//' | sort -u)
rosdep install --from-paths "$SRC" --ignore-src -y --rosdistro jazzy --skip-keys "${pip_keys[*]}"

# 2. the venv and the pip-only packages.
python3 -m venv --system-site-packages "$VENV"
"$VENV/bin/python" -m pip install -r "$ROOT/requirements/lab-pip.txt"

# 3. every key again, with the venv's pip3 first on PATH: rosdep finds the pip keys installed
#    in the venv, and fails if any key of package.xml does not resolve.
PATH="$VENV/bin:$PATH" rosdep install --from-paths "$SRC" --ignore-src -y --rosdistro jazzy \
  --as-root pip:false
echo "[lab-deps] ok: build with VOA_PYTHON=$VENV/bin/python scripts/colcon_build.sh symlink"
