#!/usr/bin/env bash
# Run the test suite as N pytest processes at once (default: one per core, at most 4), each in
# its own loopback-only network namespace (scripts/netns_run.sh) with its own ROS_DOMAIN_ID, so
# the shards share no ports (the simulated controller's fixed UR ports), no DDS discovery and
# no shared-memory segments. Much of the suite waits on sockets, timeouts and node start-up,
# so two shards on two cores take about half the wall time of one.
#
# The split comes from pytest-split: contiguous chunks of the collected tests of about equal
# stored duration (tests/test_durations.json; tests missing there count as the average), so
# a module's tests mostly stay in one shard and its module fixtures are built once. Refresh the
# durations with `make test-durations`. The configuration and rootdir are given, because pytest
# takes them from the arguments' common folder, and a --basetemp outside the repository would
# otherwise lose pyproject.toml (its timeout, markers, import mode).
#
#   scripts/pytest_shards.sh PYTHON [pytest args...]
#   VOA_TEST_SHARDS=N chooses N; VOA_TEST_SHARD_DIR (default build/pytest) holds the logs and
#   the shards' temporary folders (a run inside a run needs its own).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
py="$1"
shift
cores=$(nproc 2>/dev/null || echo 2)
shards="${VOA_TEST_SHARDS:-$(( cores < 2 ? 2 : (cores > 4 ? 4 : cores) ))}"
base_domain="${ROS_DOMAIN_ID:-77}"
out="${VOA_TEST_SHARD_DIR:-build/pytest}"  # logs and each shard's --basetemp
mkdir -p "$out"

if [ "$shards" -le 1 ]; then
  exec bash scripts/netns_run.sh "$py" -m pytest "$@"
fi

pids=()
for i in $(seq 1 "$shards"); do
  rm -rf "$out/shard-$i" "$out/shard-$i.rc"
  (
    set +e -o pipefail
    ROS_DOMAIN_ID=$(( base_domain + i - 1 )) bash scripts/netns_run.sh "$py" -m pytest \
      -c pyproject.toml --rootdir . \
      --splits "$shards" --group "$i" --splitting-algorithm duration_based_chunks \
      --durations-path tests/test_durations.json --basetemp "$out/shard-$i" "$@" 2>&1 \
      | tee "$out/shard-$i.log" | sed -u "s/^/[shard $i] /"
    echo "$?" > "$out/shard-$i.rc"
  ) &
  pids+=("$!")
done
wait "${pids[@]}" || true

# pytest's exit code 5 is "no tests collected": a shard may get none of a small selection,
# which is fine as long as some shard ran tests.
status=0 ran=0 failed=""
echo
for i in $(seq 1 "$shards"); do
  rc=$(cat "$out/shard-$i.rc" 2>/dev/null || echo 1)
  echo "=== shard $i of $shards (exit $rc): $(tail -n 1 "$out/shard-$i.log")"
  case "$rc" in
    0) ran=1 ;;
    5) ;;
    *) status=1 failed+=" $i" ;;
  esac
done
if [ "$status" -ne 0 ]; then
  echo "=== failed shards:${failed}; their whole output: $out/shard-N.log" >&2
elif [ "$ran" -eq 0 ]; then
  echo "=== no shard ran a test" >&2
  status=5
fi
exit "$status"
