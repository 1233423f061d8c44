#!/usr/bin/env bash
# Fleet load benchmark (issue 22): `fleetmap loadtest` against one
# `fleetmap serve` on a copy of an SQLite store, printing the loadtest's report
# (requests/s, p50/p99 per route, errors, server CPU and RSS, invariants).
#
#   tools/bench/fleet_load.sh STORE.db MAP ROBOTS DURATION_S [OPERATORS] [WORKERS]
#   FLEETMAP=build/tools/fleetmap SERVE_THREADS=64 JSON=1 tools/bench/fleet_load.sh ...
#
# The store is copied first, so the run's commits and reports never touch it.
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
fleetmap=${FLEETMAP:-$repo_root/build/tools/fleetmap}
store=${1:?store (SQLite file)}
map=${2:?map name}
robots=${3:?robots}
duration=${4:?duration seconds}
operators=${5:-4}
workers=${6:-32}
work=$(mktemp -d "${TMPDIR:-/tmp}/fleetmap-fleet.XXXXXX")
SERVE_PID=""
cleanup() {
  [[ -n "$SERVE_PID" ]] && kill "$SERVE_PID" 2>/dev/null && wait "$SERVE_PID" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
source "$repo_root/tools/serve_helpers.sh"

"$fleetmap" migrate --from "$store" --to "$work/load.db" --skip-blob-check >/dev/null 2>&1
robot=$("$fleetmap" token add "bench-robot-$$" --role robot --db "$work/load.db" 2>/dev/null)
operator=$("$fleetmap" token add "bench-operator-$$" --role operator --db "$work/load.db" 2>/dev/null)
start_fleetmap_serve "$fleetmap" "$work/serve.log" --db "$work/load.db" --listen 127.0.0.1:0 \
  --threads "${SERVE_THREADS:-64}" --access-log off
echo "fleet_load: $SERVE_URL, $robots robots, $operators operators, $workers workers, ${duration} s" >&2
"$fleetmap" loadtest --server "$SERVE_URL" --map "$map" --robots "$robots" --operators "$operators" \
  --duration "$duration" --workers "$workers" --robot-token "$robot" --operator-token "$operator" \
  --server-pid "$SERVE_PID" ${JSON:+--json}
