#!/usr/bin/env bash
# The main job, end to end, from a fresh Debian 12 machine:
#   1. tools/setup.sh: install the packages, build (into build/)
#   2. a real point-cloud map: import it, list its tiles, export an area
#   3. a simulated robot run: generate a dataset, import its prior map
#   4. serve that map over HTTP (token-protected) and localize the robot
#      against the server with the robot-side tile client (NDT++ and GNSS)
#   5. score the trajectories against the ground truth
#
#   tools/demo.sh               uses build/ and ../shared/data next to the repo
#   FLEETMAP_BUILD_DIR=dir      another build directory
#   FLEETMAP_DATA_DIR=dir       another data directory (holding hdl_map/map2.pcd)
#   FLEETMAP_SKIP_APT=1         setup.sh skips the package step
#   FLEETMAP_SKIP_SETUP=1       skip tools/setup.sh (the build dir is already built)
#   FLEETMAP_DEMO_DURATION=s    simulated seconds (default 60)
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}
data_dir=${FLEETMAP_DATA_DIR:-"$repo_root/../shared/data"}
duration_s=${FLEETMAP_DEMO_DURATION:-60}
fleetmap="$build_dir/tools/fleetmap"
map_pcd="$data_dir/hdl_map/map2.pcd"
work="$build_dir/demo"
demo_start=$SECONDS

step() { printf '\n== %s\n$ %s\n' "$1" "${*:2}"; "${@:2}"; }

if [[ -z "${FLEETMAP_SKIP_SETUP:-}" ]]; then
  printf '== setup: packages and build (tools/setup.sh)\n'
  FLEETMAP_BUILD_DIR="$build_dir" "$repo_root/tools/setup.sh"
fi
[[ -x "$fleetmap" ]] || { echo "demo: $fleetmap was not built" >&2; exit 1; }

# A fresh work directory each run, so the demo always tells the same story.
rm -rf "$work"
mkdir -p "$work"

# --- A real survey map -------------------------------------------------------
if [[ -f "$map_pcd" ]]; then
  # hdl_localization's map2.pcd is a 30 x 29 m campus map in local metres; we
  # georeference it at an origin of our choosing (the first import fixes it).
  origin="34.7027,137.4104,40.0"
  step "import the survey map (ENU metres from the origin, 20 m tiles)" \
    "$fleetmap" import "$map_pcd" --db "$work/map.db" --map campus --origin "$origin"
  step "importing the same file again changes nothing (same content hashes)" \
    "$fleetmap" import "$map_pcd" --db "$work/map.db" --map campus
  step "list the tiles" \
    "$fleetmap" tiles ls --db "$work/map.db" --map campus
  step "export a 20 x 20 m area around the origin" \
    "$fleetmap" export --db "$work/map.db" --map campus --box -10,-10,10,10 --out "$work/area.pcd"
  step "export the whole map in UTM (double x/y/z)" \
    "$fleetmap" export --db "$work/map.db" --map campus --frame utm --out "$work/map_utm.pcd"
  step "history of tile 0,0" \
    "$fleetmap" tiles history 0,0 --db "$work/map.db" --map campus
  printf '\n== the exported area starts with this PCD header\n'
  head -n 12 "$work/area.pcd"
else
  printf '\n== %s not found (set FLEETMAP_DATA_DIR): skipping the real-map part\n' "$map_pcd"
fi

# --- A simulated robot run, localized against the map server ----------------
dataset="$work/sim"
step "simulate ${duration_s} s of a delivery robot in a small district (dataset + prior map)" \
  "$fleetmap" sim --out "$dataset" --duration "$duration_s" --no-truth-scene --quiet
step "what the dataset holds" \
  "$fleetmap" dataset info "$dataset"
step "import the dataset's prior map (georeferenced by its metadata)" \
  "$fleetmap" import --dataset "$dataset" --db "$work/sim.db" --map sim

printf '\n== a reader token for the robot (its secret is printed once)\n'
printf '$ %s token add demo-robot --role reader --db %s\n' "$fleetmap" "$work/sim.db"
FLEETMAP_TOKEN=$("$fleetmap" token add demo-robot --role reader --db "$work/sim.db")
export FLEETMAP_TOKEN

# Port 0: the kernel picks a free loopback port; the server prints it.
printf '\n== serve the map (reads need a token), in the background\n'
printf '$ %s serve --db %s --listen 127.0.0.1:0 --access-log %s &\n' "$fleetmap" "$work/sim.db" "$work/access.log"
"$fleetmap" serve --db "$work/sim.db" --listen 127.0.0.1:0 --access-log "$work/access.log" 2>"$work/serve.log" &
serve_pid=$!
stop_server() {
  if kill -0 "$serve_pid" 2>/dev/null; then
    kill -TERM "$serve_pid" 2>/dev/null || true
    wait "$serve_pid" 2>/dev/null || true
  fi
}
trap stop_server EXIT

server_url=
for _ in $(seq 1 200); do
  server_url=$(sed -n 's|^fleetmap serve: listening on \(http://[^ ]*\).*|\1|p' "$work/serve.log")
  [[ -n "$server_url" ]] && break
  kill -0 "$serve_pid" 2>/dev/null || { cat "$work/serve.log" >&2; echo "demo: the server exited" >&2; exit 1; }
  sleep 0.05
done
[[ -n "$server_url" ]] || { echo "demo: the server did not start" >&2; exit 1; }
for _ in $(seq 1 200); do
  curl -fsS "$server_url/readyz" >/dev/null 2>&1 && break
  sleep 0.05
done
curl -fsS "$server_url/readyz" >/dev/null || { echo "demo: $server_url/readyz never answered" >&2; exit 1; }
printf 'server ready at %s\n' "$server_url"
step "the map's metadata, as a robot sees it" \
  curl -fsS -H "Authorization: Bearer $FLEETMAP_TOKEN" "$server_url/api/v1/maps/sim"
echo

# One matcher thread in both runs: a parallel reduction's summation order
# depends on the scheduler and would move the last digits between any two runs.
step "localize with NDT++ (UKF + NDT), tiles through the client from the server" \
  "$fleetmap" localize --dataset "$dataset" --server "$server_url" --map sim --method ndt++ \
  --cache-dir "$work/tile_cache" --threads 1 --out "$work/ndt++.csv"
step "the same replay straight from the database file, for comparison" \
  "$fleetmap" localize --dataset "$dataset" --db "$work/sim.db" --map sim --method ndt++ \
  --threads 1 --out "$work/ndt++_db.csv"
# Every column but the last (the wall time spent per output) must agree.
if cmp -s <(cut -d, -f1-17 "$work/ndt++.csv") <(cut -d, -f1-17 "$work/ndt++_db.csv"); then
  printf 'same trajectory through the server as from the database: %s poses identical\n' \
    "$(($(wc -l <"$work/ndt++.csv") - 2))"
else
  echo "demo: the trajectory through the server differs from the database's" >&2
  exit 1
fi
step "localize with GNSS alone (the baseline; no map needed)" \
  "$fleetmap" localize --dataset "$dataset" --method gnss --out "$work/gnss.csv"

stop_server
trap - EXIT
printf '\nserver stopped; it logged %s requests to %s\n' "$(wc -l <"$work/access.log")" "$work/access.log"

step "score both trajectories against the ground truth" \
  "$fleetmap" eval --dataset "$dataset" "$work/ndt++.csv" "$work/gnss.csv" --out "$work/eval"
# The report's pictures (errors over time, boxplots, trajectory over the map,
# GNSS histogram) with Debian's matplotlib, which setup.sh installs.
if /usr/bin/python3 -c 'import matplotlib' 2>/dev/null; then
  step "draw the report's pictures" /usr/bin/python3 "$repo_root/tools/plot_report.py" "$work/eval"
else
  printf '\n== python3-matplotlib is not installed: skipping the pictures (tools/setup.sh installs it)\n'
fi

printf '\ndemo: done in %d s; everything is in %s\n' "$((SECONDS - demo_start))" "$work"
