#!/usr/bin/env bash
# colcon build of the whole workspace (ros2_ws/src, voa_interfaces included), then a static check
# of the install tree (scripts/check_install_tree.py). The same script runs in CI (the ROS 2
# Jazzy wheels in .venv are the underlay) and in docker/Dockerfile (the image's /opt/ros/jazzy).
#
#   scripts/colcon_build.sh plain|symlink|tools
#
# MODE tools only installs the pinned colcon tool set (make setup calls it when the lab
# rehearsal can run: the rehearsal builds inside a network namespace, where pip cannot fetch).
# MODE plain = `colcon build`, symlink = `colcon build --symlink-install`; each mode has its own
# build, install and log bases under $VOA_COLCON_BASE (default build/colcon/<mode>, gitignored).
# Environment:
#   VOA_PYTHON       interpreter the nodes run with; colcon runs under it, because colcon writes
#                    its own interpreter into every installed executable (default .venv/bin/python)
#   VOA_COLCON_BASE  folder that receives build/, install/ and log/
#   VOA_COLCON_CLEAN=1  remove that folder first
# Underlay: a sourced ROS install (ROS_DISTRO set, e.g. /opt/ros/jazzy/setup.bash) is used as it
# is; otherwise the venv is the underlay, as /opt/ros/jazzy is on a lab PC (AMENT_PREFIX_PATH and
# CMAKE_PREFIX_PATH = the venv). colcon only scans ros2_ws/src (never the root pyproject.toml).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MODE="${1:-}"
case "$MODE" in
  plain) SYMLINK=() ;;
  symlink) SYMLINK=(--symlink-install) ;;
  tools) SYMLINK=() ;;
  *) echo "usage: $0 plain|symlink|tools" >&2; exit 2 ;;
esac
PY="${VOA_PYTHON:-$ROOT/.venv/bin/python}"
BASE="${VOA_COLCON_BASE:-$ROOT/build/colcon/$MODE}"
TOOLS="$ROOT/build/colcon_tools"
[ -x "$PY" ] || { echo "[colcon] no interpreter $PY (run make setup, or set VOA_PYTHON)" >&2; exit 1; }
PY_PREFIX="$("$PY" -c 'import sys; print(sys.prefix)')"

step() { CURRENT_STEP="$1"; echo "[colcon $MODE] $1"; }
trap 'echo "[colcon $MODE] FAILED in step: ${CURRENT_STEP:-start}" >&2' ERR

step "colcon tool"
if "$PY" -c "import colcon_core" 2>/dev/null; then
  COLCON_PATH=""  # provided by the interpreter (apt python3-colcon-common-extensions in Docker)
else
  # The pinned tool set goes into its own folder, so the project venv (and pytest's plugin
  # set: colcon-core pulls pytest-cov, -repeat, -rerunfailures) stays as make setup made it.
  h=$(sha256sum "$ROOT/requirements/colcon.txt" | cut -c1-16)
  if [ "$(cat "$TOOLS/.stamp" 2>/dev/null)" != "$h" ]; then
    rm -rf "$TOOLS"; mkdir -p "$ROOT/build"
    "$PY" -m pip install -q --no-deps --target "$TOOLS" -r "$ROOT/requirements/colcon.txt" \
      >"$ROOT/build/colcon_tools.log" 2>&1 || { tail -20 "$ROOT/build/colcon_tools.log" >&2; false; }
    echo "$h" > "$TOOLS/.stamp"
  fi
  COLCON_PATH="$TOOLS"
fi
[ "$MODE" = tools ] && { echo "[colcon tools] ok"; exit 0; }
# colcon-core requires setuptools < 80; it comes from the interpreter's environment.
"$PY" - <<'EOF'
import setuptools
major = int(setuptools.__version__.split(".")[0])
if major >= 80:
    raise SystemExit(f"[colcon] setuptools {setuptools.__version__}: colcon-core needs < 80")
EOF

step "underlay"
if [ -n "${ROS_DISTRO:-}" ]; then
  echo "[colcon $MODE] ROS $ROS_DISTRO from the sourced setup (AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH)"
else
  export AMENT_PREFIX_PATH="$PY_PREFIX" CMAKE_PREFIX_PATH="$PY_PREFIX"
  echo "[colcon $MODE] the venv $PY_PREFIX is the underlay"
fi
export PATH="$(dirname "$PY"):$PATH"

step "colcon build${SYMLINK[*]:+ ${SYMLINK[*]}} into $BASE"
if [ "${VOA_COLCON_CLEAN:-0}" = 1 ]; then rm -rf "$BASE"; fi
mkdir -p "$BASE"
t0=$(date +%s)
# make's -l (load limit) that colcon adds would serialise the C/C++ of voa_interfaces whenever
# the Python packages build next to it: give make the job count only.
TOOL_PYTHONPATH="${PYTHONPATH:-}"
[ -n "$COLCON_PATH" ] && TOOL_PYTHONPATH="$COLCON_PATH${TOOL_PYTHONPATH:+:$TOOL_PYTHONPATH}"
MAKEFLAGS="-j$(nproc)" PYTHONPATH="$TOOL_PYTHONPATH" \
  "$PY" -m colcon --log-base "$BASE/log" build \
  --base-paths "$ROOT/ros2_ws/src" \
  --build-base "$BASE/build" --install-base "$BASE/install" "${SYMLINK[@]}" \
  --cmake-args -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF \
  --event-handlers status- \
  >"$BASE/colcon.log" 2>&1 || { tail -60 "$BASE/colcon.log" >&2; false; }
grep -E "^Summary" "$BASE/colcon.log" || true
echo "[colcon $MODE] built in $(( $(date +%s) - t0 )) s (log: $BASE/colcon.log)"

step "install tree check"
# The install tree's environment, as `source install/setup.bash` sets it (on top of the underlay).
set +u
# shellcheck disable=SC1091
COLCON_TRACE="" source "$BASE/install/setup.bash"
set -u
"$PY" "$ROOT/scripts/check_install_tree.py" --install "$BASE/install" \
  --src "$ROOT/ros2_ws/src" --mode "$MODE"
echo "[colcon $MODE] ok"
