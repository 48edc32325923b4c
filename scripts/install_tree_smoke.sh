#!/usr/bin/env bash
# Start a node FROM A COLCON INSTALL TREE and stop it: the recorder
# (install/voa_recording/lib/voa_recording/recorder) with the install tree's setup.bash sourced on
# top of the underlay, waits until its startup log line is printed and another process sees the
# node in the ROS graph, sends SIGINT, and requires exit code 0 and the closing log line.
#
#   bash scripts/netns_run.sh bash scripts/install_tree_smoke.sh plain|symlink
#
# It starts ROS nodes, so it refuses to run outside scripts/netns_run.sh (the network rule).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MODE="${1:-}"
case "$MODE" in plain | symlink) ;; *) echo "usage: $0 plain|symlink" >&2; exit 2 ;; esac
if [ "${VOA_NETNS:-}" != 1 ]; then
  echo "[smoke] starts ROS nodes: run it through scripts/netns_run.sh" >&2
  exit 2
fi
PY="${VOA_PYTHON:-$ROOT/.venv/bin/python}"
BASE="${VOA_COLCON_BASE:-$ROOT/build/colcon/$MODE}"
INSTALL="$BASE/install"
WORK="$BASE/smoke"
TIMEOUT="${VOA_SMOKE_TIMEOUT:-60}"  # s for start-up (imports) and for the stop
rm -rf "$WORK"; mkdir -p "$WORK"
export ROS_LOG_DIR="$WORK/ros_log"

# The underlay, as in scripts/colcon_build.sh, then the install tree's setup.
if [ -z "${ROS_DISTRO:-}" ]; then
  prefix="$("$PY" -c 'import sys; print(sys.prefix)')"
  export AMENT_PREFIX_PATH="$prefix" CMAKE_PREFIX_PATH="$prefix"
fi
export PATH="$(dirname "$PY"):$PATH"
set +u
# shellcheck disable=SC1091
source "$INSTALL/setup.bash"
set -u

EXE="$INSTALL/voa_recording/lib/voa_recording/recorder"
[ -x "$EXE" ] || { echo "[smoke] $EXE not installed" >&2; exit 1; }
LOG="$WORK/recorder.log"
t0=$(date +%s)
"$EXE" --ros-args -p output:="$WORK/bag" >"$LOG" 2>&1 &
pid=$!
stop() { kill -KILL "$pid" 2>/dev/null || true; }
trap stop EXIT

# Up = the startup line in its log (the node is constructed) ...
deadline=$(( $(date +%s) + TIMEOUT ))
until grep -q "recording \[" "$LOG"; do
  if ! kill -0 "$pid" 2>/dev/null; then
    echo "[smoke] the recorder exited during start-up:" >&2; cat "$LOG" >&2; exit 1
  fi
  if [ "$(date +%s)" -ge "$deadline" ]; then
    echo "[smoke] no startup line in ${TIMEOUT} s:" >&2; cat "$LOG" >&2; exit 1
  fi
  sleep 0.2
done
# ... and visible in the graph from another process (DDS discovery inside this namespace).
"$PY" - "$TIMEOUT" <<'EOF'
import sys
import time

import rclpy

rclpy.init()
node = rclpy.create_node("voa_install_tree_smoke")
deadline = time.monotonic() + float(sys.argv[1])
try:
    while "voa_recorder" not in node.get_node_names():
        if time.monotonic() > deadline:
            raise SystemExit(f"[smoke] voa_recorder not in the graph: {node.get_node_names()}")
        rclpy.spin_once(node, timeout_sec=0.2)
finally:
    node.destroy_node()
    rclpy.shutdown()
EOF
up=$(( $(date +%s) - t0 ))

kill -INT "$pid"
rc=0
for _ in $(seq $(( TIMEOUT * 5 ))); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
if kill -0 "$pid" 2>/dev/null; then
  echo "[smoke] the recorder did not stop within ${TIMEOUT} s of SIGINT:" >&2; cat "$LOG" >&2
  exit 1
fi
wait "$pid" || rc=$?
trap - EXIT
if [ "$rc" -ne 0 ] || ! grep -q "wrote " "$LOG"; then
  echo "[smoke] the recorder exited with $rc after SIGINT (expected 0 and a 'wrote' line):" >&2
  cat "$LOG" >&2
  exit 1
fi
if ! head -1 "$EXE" | grep -q "^#!$PY"; then
  echo "[smoke] $EXE does not run $PY: $(head -1 "$EXE")" >&2; exit 1
fi
echo "[smoke] $MODE: $EXE up in ${up} s (log line + graph), SIGINT -> exit 0 after" \
  "$(( $(date +%s) - t0 - up )) s"
