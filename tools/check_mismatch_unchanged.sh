#!/usr/bin/env bash
# Checks that two fleetmap binaries judge a recorded run's map tiles alike:
# `fleetmap localize --method ndt++w --detect-mismatch --report` on one
# matcher thread over the first DURATION seconds, with every judged window
# reported (--ok-report-interval 0), so each window's counts and verdict
# of every tile are compared, not only the state changes. Compared byte
# for byte: the trajectory (without its per-scan wall time column), the
# run summary (without wall-time keys) and the mismatch log (without the
# store's receive clock), normalised as tools/check_trajectories_unchanged.sh
# does. For speed work on the mismatch monitor that must not change what it
# decides.
#
# Usage: tools/check_mismatch_unchanged.sh BEFORE_BIN AFTER_BIN DATASET DB [DURATION_S] [WORKDIR]
# Exit status 0 when all three outputs match.
set -euo pipefail

if [[ $# -lt 4 ]]; then
  echo "usage: $0 BEFORE_BIN AFTER_BIN DATASET DB [DURATION_S] [WORKDIR]" >&2
  exit 2
fi
before=$(realpath "$1")
after=$(realpath "$2")
dataset=$(realpath "$3")
db=$(realpath "$4")
duration=${5:-90}
work=${6:-/tmp/fleetmap_mismatch_check}
mkdir -p "$work"

run() {  # TAG BIN
  local tag=$1 bin=$2 dir="$work/$1"
  rm -rf "$dir"
  mkdir -p "$dir"
  # Reports are stored in the map database: each run gets a fresh copy.
  cp "$db" "$dir/map.db"
  "$bin" localize --dataset "$dataset" --db "$dir/map.db" --method ndt++w --threads 1 --duration "$duration" \
    --detect-mismatch --report --ok-report-interval 0 --mismatch-log "$dir/mismatch.jsonl" \
    --json --out "$dir/traj.csv" > "$dir/summary.json"
  rm -f "$dir/map.db"
  cut -d, -f1-17 "$dir/traj.csv" > "$dir/traj"
  jq -S 'walk(if type == "object" then
               with_entries(select(.key | test("_ms$|_ms_per_scan$|^wall_s$|^cpu_s$|^x_realtime|^out$") | not))
             else . end)' "$dir/summary.json" > "$dir/summary"
  jq -cS 'del(.received_unix_ms)' "$dir/mismatch.jsonl" > "$dir/mismatch"
}

run before "$before"
run after "$after"
failed=0
for f in traj summary mismatch; do
  if cmp -s "$work/before/$f" "$work/after/$f"; then
    echo "same     $f ($(wc -l < "$work/before/$f") lines)"
  else
    echo "DIFFERS  $f (diff $work/before/$f $work/after/$f)"
    failed=1
  fi
done
exit $failed
