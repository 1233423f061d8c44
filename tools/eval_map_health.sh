#!/usr/bin/env bash
# Map-health evaluation over named worlds: for each run, simulate it (once;
# kept in $FLEETMAP_EVAL_DIR), import its prior map, localize with mismatch
# detection and reports straight into the store, fuse the reports into
# validity and score the flags against the simulator's truth.
#
#   tools/eval_map_health.sh NAME=SIM_ARGS [NAME=SIM_ARGS ...]
#   tools/eval_map_health.sh @tools/map_health_worlds.txt [heldout|dev]
#   e.g. tools/eval_map_health.sh "urban-w1s1c=--world-seed 1 --seed 1 --corrupt 2 --change 1 --regions-in-run"
#
# A list file holds one SET:NAME=SIM_ARGS a line (# comments); the optional
# second argument keeps only that set.
#
# Every run is `fleetmap sim --duration $FLEETMAP_EVAL_DURATION (300 s)` plus
# its SIM_ARGS; FLEETMAP_EVAL_CONFIG names a localize settings file;
# FLEETMAP_EVAL_DETECTION_ARGS are added to eval-detection (e.g.
# --thin-crossings-wait to score the v6 fusion rule). Prints
# one row per run (tools/eval_map_health_table.py) and writes each run's
# outputs under $FLEETMAP_EVAL_DIR/NAME/. Which runs tuned what: docs/results.md.
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}
fleetmap="$build_dir/tools/fleetmap"
eval_dir=${FLEETMAP_EVAL_DIR:-"$build_dir/eval-health"}
duration=${FLEETMAP_EVAL_DURATION:-300}
method=${FLEETMAP_EVAL_METHOD:-ndt++}
threads=${FLEETMAP_EVAL_THREADS:-2}
# An optional localize settings file (docs/configuration.md), to score a
# detector setting without a rebuild; --method still wins over its method.
config_args=()
[[ -n ${FLEETMAP_EVAL_CONFIG:-} ]] && config_args=(--config "$FLEETMAP_EVAL_CONFIG")
read -r -a detection_args <<<"${FLEETMAP_EVAL_DETECTION_ARGS:-}"
[[ -x "$fleetmap" ]] || { echo "eval_map_health: build first ($fleetmap missing)" >&2; exit 1; }
[[ $# -gt 0 ]] || { sed -n '2,19p' "${BASH_SOURCE[0]}"; exit 2; }
mkdir -p "$eval_dir"
if [[ $1 == @* ]]; then
  list=${1#@}
  only=${2:-}
  specs=()
  while IFS= read -r line; do
    [[ -z $line || $line == \#* ]] && continue
    set_name=${line%%:*}
    [[ -n $only && $set_name != "$only" ]] && continue
    specs+=("${line#*:}")
  done <"$list"
  set -- "${specs[@]}"
fi

results=()
for spec in "$@"; do
  name=${spec%%=*}
  read -r -a sim_args <<<"${spec#*=}"
  run="$eval_dir/$name"
  mkdir -p "$run"
  dataset="$run/dataset"
  if [[ ! -f "$dataset/metadata.json" ]]; then
    "$fleetmap" sim --out "$dataset" --duration "$duration" --overwrite --quiet "${sim_args[@]}" >"$run/sim.txt"
  fi
  rm -f "$run/map.db" "$run/map.db-wal" "$run/map.db-shm"
  "$fleetmap" import --dataset "$dataset" --db "$run/map.db" --map sim >"$run/import.txt"
  "$fleetmap" localize --dataset "$dataset" --db "$run/map.db" --map sim --method "$method" "${config_args[@]}" --detect-mismatch \
    --report --robot-id robot-1 --threads "$threads" --json --out "$run/trajectory.csv" >"$run/localize.json"
  "$fleetmap" tiles validity --db "$run/map.db" --map sim --update --json >"$run/validity.json"
  "$fleetmap" eval-detection --dataset "$dataset" --db "$run/map.db" --map sim --robot robot-1 --json \
    "${detection_args[@]}" --out "$run/detection" >"$run/detection.json"
  "$fleetmap" eval --dataset "$dataset" "$run/trajectory.csv" --json >"$run/eval.json" 2>/dev/null || true
  results+=("$name=$run")
done
python3 "$repo_root/tools/eval_map_health_table.py" "${results[@]}"
