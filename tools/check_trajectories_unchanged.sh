#!/usr/bin/env bash
# Checks that two fleetmap binaries localize a short simulated run to the
# same bytes: every method (gnss, imu, ndt+, ndt++, ndt++w, loam), ndt++w
# also with map-mismatch detection and reports, the matcher on one thread
# (compared byte for byte) and on the default threads (reported only, see
# `cases`). For refactors that must not change behaviour.
#
# Compared after dropping what measures wall time, not behaviour:
#   - trajectory CSV: the processing_ms column (18th, per-output time);
#   - run summary (--json): keys with wall time in them (*_ms, *_ms_per_scan,
#     wall_s, cpu_s, x_realtime*);
#   - mismatch log: received_unix_ms (the clock when the store took the
#     report).
#
# Usage: tools/check_trajectories_unchanged.sh BEFORE_BIN AFTER_BIN [WORKDIR]
# The dataset (60 s, one corrupted map region) is made with BEFORE_BIN in
# WORKDIR (default /tmp/fleetmap_trajectory_check) and kept for reruns, as
# are the outputs of a binary already run there. Pass the same binary twice
# to check that the runs themselves are deterministic.
# Exit status 0 when every strict case matches.
set -euo pipefail

if [[ $# -lt 2 ]]; then
  echo "usage: $0 BEFORE_BIN AFTER_BIN [WORKDIR]" >&2
  exit 2
fi
before=$(realpath "$1")
after=$(realpath "$2")
work=${3:-/tmp/fleetmap_trajectory_check}
mkdir -p "$work"
cd "$work"

if [[ ! -f ds/metadata.json || ! -f map.db ]]; then
  rm -rf ds map.db
  "$before" sim --out ds --duration 60 --corrupt 1 --regions-along 10,70 --no-truth-scene --threads 2 --quiet
  "$before" import --dataset ds --db map.db --map sim > /dev/null
fi

# name|strict or loose|localize arguments. With more than one matcher
# thread the NDT and LOAM sums are reduced in whatever order the threads
# finish, so such runs differ in the last digits (and then in later
# decisions) even between two runs of one binary: those cases are "loose",
# reported but not failed. Single-threaded runs must match byte for byte.
cases=(
  "gnss|strict|--method gnss"
  "imu|strict|--method imu"
  "ndt+_t1|strict|--method ndt+ --threads 1"
  "ndt++_t1|strict|--method ndt++ --threads 1"
  "ndt++w_t1|strict|--method ndt++w --threads 1"
  "ndt++w_mismatch_t1|strict|--method ndt++w --threads 1 --detect-mismatch --report"
  "loam_t1|strict|--method loam --threads 1"
  "ndt+|loose|--method ndt+"
  "ndt++|loose|--method ndt++"
  "ndt++w|loose|--method ndt++w"
  "ndt++w_mismatch|loose|--method ndt++w --detect-mismatch --report"
  "loam|loose|--method loam"
)

normalize() {  # DIR NAME
  local dir=$1 name=$2
  cut -d, -f1-17 "$dir/$name.csv" > "$dir/$name.traj"
  jq -S 'walk(if type == "object" then
                 with_entries(select(.key | test("_ms$|_ms_per_scan$|^wall_s$|^cpu_s$|^x_realtime|^out$") | not))
               else . end)' "$dir/$name.json" > "$dir/$name.summary"
  if [[ -f "$dir/$name.mismatch.jsonl" ]]; then
    jq -cS 'del(.received_unix_ms)' "$dir/$name.mismatch.jsonl" > "$dir/$name.mismatch"
  fi
  rm -f "$dir/$name.csv" "$dir/$name.json" "$dir/$name.mismatch.jsonl"
}

run_all() {  # TAG BIN
  local tag=$1 bin=$2
  # A rerun with the same binary reuses the outputs it already made.
  local bin_sum
  bin_sum=$(sha256sum < "$bin")
  if [[ ! -f "$tag.bin" || "$(cat "$tag.bin")" != "$bin_sum" ]]; then
    rm -rf "$tag"
    echo "$bin_sum" > "$tag.bin"
  fi
  mkdir -p "$tag"
  for c in "${cases[@]}"; do
    local name=${c%%|*} args=${c##*|}
    [[ -f "$tag/$name.traj" ]] && continue
    local extra=()
    if [[ $args == *"--report"* ]]; then
      # Reports are stored in the map database: each run gets a fresh copy.
      cp map.db "$tag/$name.db"
      extra+=(--db "$tag/$name.db" --mismatch-log "$tag/$name.mismatch.jsonl")
    elif [[ $args != *"loam"* ]]; then
      extra+=(--db map.db)
    fi
    # shellcheck disable=SC2086
    "$bin" localize --dataset ds --map sim $args "${extra[@]}" --json --out "$tag/$name.csv" > "$tag/$name.json"
    rm -f "$tag/$name.db"
    normalize "$tag" "$name"
  done
  (cd "$tag" && sha256sum -- * > ../"$tag".sha256)
}

run_all before "$before"
run_all after "$after"

passed=0 failed=0
for c in "${cases[@]}"; do
  name=${c%%|*} rest=${c#*|}
  kind=${rest%%|*}
  same=1
  for file in before/"$name".*; do
    file=${file#before/}
    cmp -s "before/$file" "after/$file" || same=0
  done
  if [[ $kind == strict ]]; then
    if [[ $same == 1 ]]; then
      passed=$((passed + 1))
      echo "same     $name"
    else
      failed=$((failed + 1))
      echo "DIFFERS  $name (diff $work/before/$name.* $work/after/$name.*)"
    fi
  else
    echo "$([[ $same == 1 ]] && echo "same    " || echo "differs ") $name (loose: multi-threaded, not reproducible run to run)"
  fi
done
echo "sums: $work/before.sha256 $work/after.sha256"
echo "trajectories: $passed passed, $failed failed"
[[ $failed -eq 0 ]]
