#!/usr/bin/env bash
# The full-size live check of `fleetmap robot` (docs/robot.md): a simulated
# run of SECONDS (default 120) is imported and served by `fleetmap serve`
# (robot token), then played at RATE (default 1) into `fleetmap robot` on
# loopback. Prints the robot's /metrics latency quantiles, sweeps and skips,
# and its exit summary.
#
#   tools/bench/robot_live.sh [BUILD_DIR]
#   env: SECONDS_RUN=120 RATE=1 THREADS=2 KEEP=1 (keep the work dir)
#        REUSE=DIR (a kept work dir: its run and map.db, no new simulation)
#        ROBOT_OPTIONS="--wait-for-tiles" (more robot flags)
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
build_dir=${1:-${FLEETMAP_BUILD_DIR:-"$repo_root/build"}}
fm="$build_dir/tools/fleetmap"
seconds=${SECONDS_RUN:-120}
rate=${RATE:-1}
threads=${THREADS:-2}
[[ -x "$fm" ]] || { echo "robot_live: build first ($fm missing)" >&2; exit 2; }
for tool in curl python3; do command -v "$tool" >/dev/null || { echo "robot_live: $tool missing" >&2; exit 2; }; done
# shellcheck source=../serve_helpers.sh
source "$repo_root/tools/serve_helpers.sh"

if [[ -n "${REUSE:-}" ]]; then
  work=$REUSE
  KEEP=1
else
  work=$(mktemp -d "${TMPDIR:-/tmp}/fleetmap-robot-live.XXXXXX")
fi
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  [[ -n "${KEEP:-}" ]] && echo "robot_live: kept $work" || rm -rf "$work"
}
trap cleanup EXIT
cd "$work"

if [[ -z "${REUSE:-}" ]]; then
  "$fm" sim --out run --duration "$seconds" --no-truth-scene --quiet
  "$fm" import --dataset run --db map.db --map city >/dev/null
fi
token=$("$fm" token add "robot-$$" --role robot --db map.db --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["secret"])')
start_fleetmap_serve "$fm" serve.log --db map.db --listen 127.0.0.1:0 --access-log off
pids+=("$SERVE_PID")
start_unix=$(python3 -c 'import json; print(repr(json.load(open("run/metadata.json"))["start_unix_s"]))')

"$fm" robot --server "$SERVE_URL" --map city --token "$token" --rig run --epoch-unix "$start_unix" \
  --cut-azimuth 180 --listen 127.0.0.1 --lidar-port 0 --nmea-port 0 --sensor-port 0 --http 127.0.0.1:0 \
  --threads "$threads" --trajectory live.csv ${ROBOT_OPTIONS:-} >robot.out 2>robot.log &
robot_pid=$!
pids+=("$robot_pid")
ports=""
for _ in $(seq 300); do
  ports=$(sed -n 's/.*lidar udp \([0-9]*\), nmea udp \([0-9]*\), sensor udp \([0-9]*\), http \([0-9]*\).*/\1 \2 \3 \4/p' robot.log)
  [[ -n "$ports" ]] && break
  sleep 0.1
done
[[ -n "$ports" ]] || { cat robot.log >&2; exit 1; }
read -r lidar nmea sensor http <<<"$ports"
# Position packets go to a UDP port nobody binds (the HTTP port is TCP only).
"$fm" play run --udp "127.0.0.1:$lidar" --rate "$rate" --position-port "$http" --nmea-port "$nmea" \
  --sensor-port "$sensor"
sleep 1
curl -sf "http://127.0.0.1:$http/metrics" >metrics.txt
kill -TERM "$robot_pid"
wait "$robot_pid"
python3 - metrics.txt <<'PY'
import sys
m = {}
for line in open(sys.argv[1]):
    if line.startswith('#') or not line.strip():
        continue
    name, value = line.rsplit(' ', 1)
    m[name] = float(value)
q = lambda k: 1e3 * m['fleetmap_robot_latency_seconds{quantile="%s"}' % k]
print("latency (last 4096 sweeps): p50 %.1f ms, p90 %.1f ms, p99 %.1f ms; run max %.1f ms" %
      (q("0.5"), q("0.9"), q("0.99"), 1e3 * m["fleetmap_robot_latency_max_seconds"]))
print("sweeps %d, skipped %d, poses %d (tracking %d), bad packets %d, GNSS late %d" % (
    m["fleetmap_robot_sweeps_total"], m["fleetmap_robot_sweeps_skipped_total"], m["fleetmap_robot_poses_total"],
    m['fleetmap_robot_poses_by_status_total{status="tracking"}'],
    sum(v for k, v in m.items() if k.startswith("fleetmap_robot_bad_packets_total")),
    m["fleetmap_robot_gnss_late_total"]))
PY
cat robot.out
