#!/usr/bin/env bash
# The main job, end to end, from a fresh Debian 12 machine:
#   1. tools/setup.sh: install the packages, build (into build/)
#   2. a real point-cloud map: import it, list its tiles, export an area
#   3. a simulated robot run over a map with a corrupted and a changed region
#      on its route: generate the dataset, import its prior map
#   4. serve that map over HTTP (token-protected) and localize the robot
#      against the server with the robot-side tile client (NDT++ and GNSS)
#   5. the repair loop, as the fleet runs it: robot 1 localizes with mismatch
#      detection and reports to the server, which fuses them into tile
#      validity and flags tiles; the flagged tiles are rebuilt from robot 1's
#      recording and committed through the gate, over HTTP with the
#      operator's token (the repair engine need not run next to the map
#      store); a second pass (another
#      robot run over the same world) localizes against the server and gets
#      the repaired versions through its tile client
#   6. score both passes against the ground truth and print a summary
#
#   tools/demo.sh               uses build/ and the real map in tests/data
#   FLEETMAP_BUILD_DIR=dir      another build directory
#   FLEETMAP_DATA_DIR=dir       another data directory (holding hdl_map/map2.pcd)
#   FLEETMAP_SKIP_APT=1         setup.sh skips the package step
#   FLEETMAP_SKIP_SETUP=1       skip tools/setup.sh (the build dir is already built)
#   FLEETMAP_DEMO_DURATION=s    simulated seconds per pass (default 160; at least
#                               ~150 s so both regions fit on the driven stretch)
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}
data_dir=${FLEETMAP_DATA_DIR:-"$repo_root/tests/data"}
duration_s=${FLEETMAP_DEMO_DURATION:-160}
fleetmap="$build_dir/tools/fleetmap"
map_pcd="$data_dir/hdl_map/map2.pcd"
work="$build_dir/demo"
demo_start=$SECONDS

# Token secrets are never echoed: the printed command shows <token> instead.
secrets=()
masked() {
  local text=$* secret
  for secret in "${secrets[@]}"; do text=${text//"$secret"/<token>}; done
  printf '%s' "$text"
}
step() { printf '\n== %s\n$ %s\n' "$1" "$(masked "${@:2}")"; "${@:2}"; }
# Like step, but stdout goes to a file (the summary reads it back).
step_to() {
  local out=$1
  shift
  printf '\n== %s\n$ %s > %s\n' "$1" "$(masked "${@:2}")" "$out"
  "${@:2}" >"$out"
}
python=/usr/bin/python3
[[ -x "$python" ]] || python=python3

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

# --- A simulated robot run over a partly wrong map, localized against the server
# One corrupted map region (points removed) and one changed world region (a
# construction hoarding the map lacks), both on the stretch of route this run
# drives (--regions-in-run), so a short run meets them and drives on past them.
dataset="$work/sim"
dataset2="$work/sim_pass2"
scenario=(--duration "$duration_s" --corrupt 1 --change 1 --regions-in-run)
step "simulate ${duration_s} s of a delivery robot in a small district, with a corrupted and a changed region on its route" \
  "$fleetmap" sim --out "$dataset" "${scenario[@]}" --quiet
step "what the dataset holds" \
  "$fleetmap" dataset info "$dataset"
printf '\n== where the map is wrong (the simulator'"'"'s truth; the fleet does not see this)\n'
"$python" - "$dataset/truth/regions.json" <<'PY'
import json, sys
t = json.load(open(sys.argv[1]))
for r in t["corruptions"] + t["changes"]:
    print(f"  region {r['id']} {r['kind']:<16} at route metre {r['route_s_m']:5.0f}  centre ({r['center_m'][0]:.0f}, {r['center_m'][1]:.0f}) m: {r['description']}")
PY
step "import the dataset's prior map (georeferenced by its metadata)" \
  "$fleetmap" import --dataset "$dataset" --db "$work/sim.db" --map sim

# Tokens, each printed once: a reader for the plain replays, a robot token per
# robot (reports need the robot role), an operator for the repair.
new_token() {
  printf '$ %s token add %s --role %s --db %s\n' "$fleetmap" "$1" "$2" "$work/sim.db" >&2
  "$fleetmap" token add "$1" --role "$2" --db "$work/sim.db"
}
printf '\n== tokens: a reader, a robot token per robot, an operator (the demo keeps the secrets in variables)\n'
FLEETMAP_TOKEN=$(new_token demo-robot reader)
export FLEETMAP_TOKEN
robot1_token=$(new_token robot-1 robot)
robot2_token=$(new_token robot-2 robot)
operator_token=$(new_token operator-ana operator)
secrets=("$FLEETMAP_TOKEN" "$robot1_token" "$robot2_token" "$operator_token")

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
api="$server_url/api/v1/maps/sim"
get() { curl -fsS -H "Authorization: Bearer $1" "$2"; }  # get TOKEN URL
step "the map's metadata, as a robot sees it" get "$FLEETMAP_TOKEN" "$api"
echo
# The map's revision before anything is repaired: the change feed starts here.
revision_before=$(get "$FLEETMAP_TOKEN" "$api" | "$python" -c 'import json,sys; print(json.load(sys.stdin)["current_revision"])')

# One matcher thread in every run: a parallel reduction's summation order
# depends on the scheduler and would move the last digits between any two runs.
step "localize with NDT++ (UKF + NDT), tiles through the client from the server" \
  "$fleetmap" localize --dataset "$dataset" --server "$server_url" --map sim --method ndt++ \
  --cache-dir "$work/tile_cache_reader" --threads 1 --out "$work/ndt++.csv"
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

# --- The repair loop --------------------------------------------------------
# Pass 1: robot 1 judges every tile in view while it localizes, leaves tiles
# it finds broken out of the match, and uploads its mismatch reports through
# its outbox; the server fuses them into each tile's validity (docs/validity.md).
step "pass 1: robot 1 localizes with mismatch detection and reports to the server" \
  "$fleetmap" localize --dataset "$dataset" --server "$server_url" --token "$robot1_token" --map sim \
  --method ndt++ --detect-mismatch --report --robot-id robot-1 --cache-dir "$work/tile_cache_robot" \
  --threads 1 --out "$work/pass1.csv"
step "the tiles the server flagged for repair" get "$FLEETMAP_TOKEN" "$api/flagged"
echo
step "validity of every tile the reports touched (straight from the store)" \
  "$fleetmap" tiles validity --db "$work/sim.db" --map sim
step "flags against the simulator's truth: which tiles were really broken" \
  "$fleetmap" eval-detection --dataset "$dataset" --db "$work/sim.db" --map sim --robot robot-1 --out "$work/detection"

flagged=$("$fleetmap" tiles validity --db "$work/sim.db" --map sim --flagged --json |
  "$python" -c 'import json,sys; print(len(json.load(sys.stdin)["tiles"]))')
if ((flagged > 0)); then
  # The repair engine talks to the server like any other client: flags,
  # heads and the valid map around the broken tiles come from it, and the
  # versions go to it under the token's name. Committing needs the operator
  # role: a robot's token is refused before any work is done.
  printf '\n== a robot token may not commit repairs: refused before the rebuild starts\n$ %s\n' \
    "$(masked "$fleetmap" repair --flagged --dataset "$dataset" --server "$server_url" --token "$robot1_token" --map sim --trajectory "$work/pass1.csv")"
  if "$fleetmap" repair --flagged --dataset "$dataset" --server "$server_url" --token "$robot1_token" --map sim \
    --trajectory "$work/pass1.csv" 2>"$work/repair_refused.txt"; then
    echo "demo: a robot token was allowed to commit a repair" >&2
    exit 1
  fi
  cat "$work/repair_refused.txt"
  step_to "$work/repair.json" "repair the $flagged flagged tiles from robot 1's recording through the server: LOAM anchored on NDT, OctoMap fusion, held-out validation, gated commit" \
    "$fleetmap" repair --flagged --dataset "$dataset" --server "$server_url" --token "$operator_token" --map sim \
    --trajectory "$work/pass1.csv" --evaluate-against "$dataset/truth/current_scene.pcd" --json
  "$python" - "$work/repair.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
for s in r["stretches"]:
    if "error" in s:
        print(f"  stretch {s['t_begin_s']:.1f}..{s['t_end_s']:.1f} s skipped: {s['error']}")
        continue
    b = s["rebuild"]
    print(f"  stretch {s['t_begin_s']:.1f}..{s['t_end_s']:.1f} s: {b['loam_sweeps']} LOAM sweeps, {b['anchors']} NDT anchors "
          f"({'both ends' if b['anchored_both_sides'] else 'one side only'}), {b['fused_sweeps']} fused, {b['heldout_sweeps']} held out")
    for t in s["tiles"]:
        k = t["key"]
        truth = t.get("truth", {})
        acc = f"  truth mean {truth['mean_m']:.3f} m" if "mean_m" in truth else ""
        c = t.get("commit", {})
        committed = f"v{c['version']} {c['state']} by {c['author']}" if "version" in c else f"not committed: {c.get('error', '')}"
        if t.get("confirmation", {}).get("state") == "confirmed":
            committed = f"head v{t['confirmation']['version']} confirmed (it explains the recording as well), nothing committed"
        print(f"  tile {k[0]},{k[1]}: {t['points']} points, held-out {t['heldout']['converged']}/{t['heldout']['sweeps']} converged, "
              f"seam step {t['seam_step_m']:.3f} m{acc} -> gate {'passed' if t['gate']['publish'] else 'failed'}, "
              f"{committed}")
        for reason in t["gate"]["reasons"]:
            print(f"      {reason}")
print(f"  {r['published']} published, {r['proposed']} left proposed for an operator ({r['target']})")
PY
else
  printf '\n== no tile was flagged: nothing to repair (see the detection figures above)\n'
  echo '{"stretches": [], "published": 0, "proposed": 0}' >"$work/repair.json"
fi
# The feed and the review queue as a robot and an operator see them, one line
# per version (the full JSON carries each repair's evidence).
versions_digest() {  # KEY (the JSON array's name)
  "$python" -c '
import json, sys
j = json.load(sys.stdin)
for v in j[sys.argv[1]]:
    print("  tile %d,%d v%d %-9s %-7s by %s: %s" % (v["ix"], v["iy"], v["version"], v["state"], v["source"], v["author"], v["message"]))
print("  (%d versions)" % len(j[sys.argv[1]]))' "$1"
}
printf '\n== what the fleet sees change: the change feed since revision %s\n$ get <token> %s\n' "$revision_before" "$api/changes?since=$revision_before"
get "$FLEETMAP_TOKEN" "$api/changes?since=$revision_before" | versions_digest changes
printf '\n== versions waiting for an operator'"'"'s verdict\n$ get <token> %s\n' "$api/proposed"
get "$operator_token" "$api/proposed" | versions_digest versions

# Pass 2: a new run over the same world (same --world-seed and scenario, its
# own sensor noise), with robot 1's tile cache: the client revalidates what it
# holds and downloads only the tiles that have a new head.
step "simulate pass 2: ${duration_s} s over the same world, new sensor noise (no prior map: it is on the server)" \
  "$fleetmap" sim --out "$dataset2" --seed 2 "${scenario[@]}" --no-prior-map --no-truth-scene --quiet
cmp -s "$dataset/truth/regions.json" "$dataset2/truth/regions.json" ||
  { echo "demo: pass 2 does not drive the same scenario as pass 1" >&2; exit 1; }
step "pass 2: localize against the server, repaired tiles arriving through the client" \
  "$fleetmap" localize --dataset "$dataset2" --server "$server_url" --token "$robot2_token" --map sim \
  --method ndt++ --detect-mismatch --report --robot-id robot-2 --cache-dir "$work/tile_cache_robot" \
  --threads 1 --out "$work/pass2.csv"
step "validity after pass 2" "$fleetmap" tiles validity --db "$work/sim.db" --map sim

stop_server
trap - EXIT
printf '\nserver stopped; it logged %s requests to %s\n' "$(wc -l <"$work/access.log")" "$work/access.log"

step "score pass 1 (and the GNSS baseline) against the ground truth" \
  "$fleetmap" eval --dataset "$dataset" "$work/pass1.csv" "$work/gnss.csv" --out "$work/eval"
step "score pass 2 against its ground truth" \
  "$fleetmap" eval --dataset "$dataset2" "$work/pass2.csv" --out "$work/eval_pass2"
# Localization inside the tiles that were flagged against the rest of the route.
rebuilt_tiles=$("$python" -c '
import json, sys
r = json.load(open(sys.argv[1]))
keys = [t["key"] for s in r["stretches"] for t in s.get("tiles", [])]
print(";".join("%d,%d" % (k[0], k[1]) for k in keys))' "$work/repair.json")
if [[ -n "$rebuilt_tiles" ]]; then
  step_to "$work/tiles_pass1.json" "pass 1: error inside the rebuilt tiles (then still broken) vs the rest" \
    "$fleetmap" eval-tiles --dataset "$dataset" --trajectory "$work/pass1.csv" --tiles "$rebuilt_tiles" --json
  step_to "$work/tiles_pass2.json" "pass 2: error inside the rebuilt tiles vs the rest" \
    "$fleetmap" eval-tiles --dataset "$dataset2" --trajectory "$work/pass2.csv" --tiles "$rebuilt_tiles" --json
fi
# The report's pictures (errors over time, boxplots, trajectory over the map,
# GNSS histogram) with Debian's matplotlib, which setup.sh installs.
if /usr/bin/python3 -c 'import matplotlib' 2>/dev/null; then
  step "draw the report's pictures" /usr/bin/python3 "$repo_root/tools/plot_report.py" "$work/eval"
else
  printf '\n== python3-matplotlib is not installed: skipping the pictures (tools/setup.sh installs it)\n'
fi

# --- Summary: the figures as measured, whatever they are ---------------------
printf '\n== summary of the repair loop\n'
"$python" - "$work" <<'PY'
import json, os, sys
w = sys.argv[1]
def load(name):
    path = os.path.join(w, name)
    return json.load(open(path)) if os.path.exists(path) else None
d = load("detection/detection.json")
if d:
    fmt = lambda v: "n/a" if v is None else f"{v:.2f}"
    # "true" lists tiles with their figures, "missed" and "false" bare keys.
    key = lambda t: t["key"] if isinstance(t, dict) else t
    keys = lambda ts: " ".join(f"{key(t)[0]},{key(t)[1]}" for t in ts) or "-"
    print(f"detection  {d['detected']} of {d['true_tiles']} truly broken tiles flagged (recall {fmt(d['recall'])}), "
          f"{d['false_flags']} false flags (precision {fmt(d['precision'])}), latency median {fmt(d['latency_median_s'])} s "
          f"from the detector's first sight of the tile")
    # The flag's latency from each of eval-detection's starting points (docs/validity.md).
    lat = d.get("latency", {})
    since = [("tile_seen", "the tile's first scan"), ("damage_seen", "the first return on the damage"),
             ("change_seen", "20 returns on the change")]
    parts = [f"{fmt(lat[k]['median_s'])} / {fmt(lat[k]['p90_s'])} s from {what}" for k, what in since if k in lat]
    if parts:
        print("           latency median / p90: " + ", ".join(parts))
    print(f"           broken: {keys(d['true'])}; missed: {keys(d['missed'])}; false: {keys(d['false'])}")
r = load("repair.json")
tiles = [t for s in r["stretches"] for t in s.get("tiles", [])]
if tiles:
    passed = sum(t["gate"]["publish"] for t in tiles)
    acc = [t["truth"]["mean_m"] for t in tiles if "mean_m" in t.get("truth", {})]
    print(f"repair     {len(tiles)} tiles rebuilt, gate passed {passed}, failed {len(tiles) - passed}; "
          f"{r['published']} published, {r['proposed']} proposed"
          + (f"; mean distance to the true scene {sum(acc) / len(acc):.3f} m (per tile {', '.join(f'{a:.3f}' for a in acc)})" if acc else ""))
else:
    print("repair     nothing rebuilt")
for name, path in (("pass 1", "eval/summary.json"), ("pass 2", "eval_pass2/summary.json")):
    e = load(path)
    for t in e["trajectories"]:
        if t["file"].endswith("gnss.csv"):
            continue
        h = t["horizontal_m"]
        print(f"{name}     ndt++ ATE {t['ate_rmse_m']:.3f} m, max {h['max_abs']:.3f} m, p95 {h['p95_abs']:.3f} m, {t['divergences']} divergences")
    g = e.get("gnss_receiver")
for name, path in (("pass 1", "tiles_pass1.json"), ("pass 2", "tiles_pass2.json")):
    e = load(path)
    if not e:
        continue
    i, o = e["inside"], e["intact"]
    if i["poses"] and o["poses"]:
        print(f"{name}     in the rebuilt tiles sigma_h {i['sigma_h_m']:.3f} m (max {i['max_h_m']:.3f} m, {i['poses']} poses) "
              f"vs intact {o['sigma_h_m']:.3f} m: ratio {e['sigma_ratio']:.2f}")
PY

printf '\ndemo: done in %d s; everything is in %s\n' "$((SECONDS - demo_start))" "$work"
