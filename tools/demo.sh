#!/usr/bin/env bash
# The main job, for now: import a real point-cloud map, list its tiles, export
# an area. Run after tools/setup.sh (which builds into build/).
#
#   tools/demo.sh               uses build/ and ../shared/data next to the repo
#   FLEETMAP_BUILD_DIR=dir      another build directory
#   FLEETMAP_DATA_DIR=dir       another data directory (holding hdl_map/map2.pcd)
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}
data_dir=${FLEETMAP_DATA_DIR:-"$repo_root/../shared/data"}
fleetmap="$build_dir/tools/fleetmap"
map_pcd="$data_dir/hdl_map/map2.pcd"
work="$build_dir/demo"

[[ -x "$fleetmap" ]] || { echo "demo: $fleetmap not built; run tools/setup.sh first" >&2; exit 1; }
[[ -f "$map_pcd" ]] || { echo "demo: $map_pcd not found (set FLEETMAP_DATA_DIR)" >&2; exit 1; }

# A fresh database each run, so the demo always tells the same story.
mkdir -p "$work"
rm -f "$work/map.db" "$work/map.db-wal" "$work/map.db-shm" "$work/area.pcd" "$work/map_utm.pcd"

step() { printf '\n== %s\n$ %s\n' "$1" "${*:2}"; "${@:2}"; }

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
printf '\ndemo: database %s, area %s, UTM map %s\n' "$work/map.db" "$work/area.pcd" "$work/map_utm.pcd"
