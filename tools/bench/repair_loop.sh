#!/usr/bin/env bash
# The demo's repair loop without the server (tools/demo.sh steps 5-6, reports
# and commits straight into the store), staged so the repair can be re-run
# on the same pass-1 state:
#
#   tools/bench/repair_loop.sh DIR [sim|pass1|repair|pass2]...
#
#   sim     simulate pass 1 and pass 2 (the demo's world and scenario; once)
#   pass1   import the prior map, localize with detection and reports, fuse
#           validity; keeps DIR/pass1.db (the state the repair starts from)
#   repair  copy pass1.db to loop.db, repair the flagged tiles from pass 1's
#           recording (DIR/repair.json): each rebuilt and published, left
#           proposed, or its head confirmed (repair/head_confirmation.hpp)
#   pass2   localize pass 2 on loop.db with detection and reports, fuse
#           validity (DIR/validity2.json), error inside the rebuilt tiles
#           (DIR/tiles_pass2.json); prints the summary
#   baseline  simulate the same world's survey without the damage (no
#           --corrupt/--change), import it and localize pass 2 on it
#           (DIR/pass2_baseline.csv): what the rebuilt tiles would give
#           intact. On a survey with pose drift a robot's error is mostly the
#           map's own and varies along the route (docs/results.md), so pass2
#           then reports the error inside the rebuilt tiles against this
#           too (run it before pass2; pass2 uses it when the file exists)
# No stage given: sim pass1 repair pass2. FLEETMAP_BUILD_DIR as in tools/demo.sh;
# FLEETMAP_LOOP_SIM_ARGS replaces the demo's scenario (another world), e.g.
# "--style campus --world-seed 61 --corrupt 2 --change 1 --regions-in-run";
# FLEETMAP_DEMO_DURATION as in the demo (160 s).
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}
fleetmap="$build_dir/tools/fleetmap"
duration_s=${FLEETMAP_DEMO_DURATION:-160}
[[ $# -ge 1 ]] || { sed -n '2,29p' "${BASH_SOURCE[0]}"; exit 2; }
work=$1
shift
stages=("$@")
[[ ${#stages[@]} -gt 0 ]] || stages=(sim pass1 repair pass2)
[[ -x "$fleetmap" ]] || { echo "repair_loop: $fleetmap was not built" >&2; exit 1; }
mkdir -p "$work"
read -r -a scenario <<<"${FLEETMAP_LOOP_SIM_ARGS:---corrupt 1 --change 1 --regions-in-run}"
scenario=(--duration "$duration_s" "${scenario[@]}")
t() { local t0=$SECONDS; "$@"; printf '  (%d s) %s\n' "$((SECONDS - t0))" "$*" >&2; }

for stage in "${stages[@]}"; do
  case $stage in
    sim)
      [[ -f "$work/sim/metadata.json" ]] || t "$fleetmap" sim --out "$work/sim" "${scenario[@]}" --quiet
      [[ -f "$work/sim_pass2/metadata.json" ]] ||
        t "$fleetmap" sim --out "$work/sim_pass2" --seed 2 "${scenario[@]}" --no-prior-map --no-truth-scene --quiet
      ;;
    pass1)
      rm -f "$work"/pass1.db*
      t "$fleetmap" import --dataset "$work/sim" --db "$work/pass1.db" --map sim >"$work/import.txt"
      t "$fleetmap" localize --dataset "$work/sim" --db "$work/pass1.db" --map sim --method ndt++ --detect-mismatch \
        --report --robot-id robot-1 --threads 1 --out "$work/pass1.csv" >"$work/pass1.txt"
      t "$fleetmap" tiles validity --db "$work/pass1.db" --map sim --update --json >"$work/validity1.json"
      t "$fleetmap" eval-detection --dataset "$work/sim" --db "$work/pass1.db" --map sim --robot robot-1 --json \
        --out "$work/detection" >"$work/detection.json"
      ;;
    repair)
      rm -f "$work"/loop.db*
      cp "$work/pass1.db" "$work/loop.db"
      t "$fleetmap" repair --flagged --dataset "$work/sim" --db "$work/loop.db" --map sim \
        --trajectory "$work/pass1.csv" --evaluate-against "$work/sim/truth/current_scene.pcd" --json \
        >"$work/repair.json"
      ;;
    baseline)
      undamaged=()
      skip=0
      for a in "${scenario[@]}"; do
        if ((skip)); then
          skip=0
        elif [[ $a == --corrupt || $a == --change || $a == --vegetation-change ]]; then
          skip=1
        else
          undamaged+=("$a")
        fi
      done
      [[ -f "$work/sim_baseline/metadata.json" ]] ||
        t "$fleetmap" sim --out "$work/sim_baseline" "${undamaged[@]}" --no-truth-scene --quiet
      rm -f "$work"/baseline.db*
      t "$fleetmap" import --dataset "$work/sim_baseline" --db "$work/baseline.db" --map sim >"$work/import_baseline.txt"
      t "$fleetmap" localize --dataset "$work/sim_pass2" --db "$work/baseline.db" --map sim --method ndt++ \
        --threads 1 --out "$work/pass2_baseline.csv" >"$work/pass2_baseline.txt"
      ;;
    pass2)
      t "$fleetmap" localize --dataset "$work/sim_pass2" --db "$work/loop.db" --map sim --method ndt++ \
        --detect-mismatch --report --robot-id robot-2 --threads 1 --out "$work/pass2.csv" >"$work/pass2.txt"
      t "$fleetmap" tiles validity --db "$work/loop.db" --map sim --update --json >"$work/validity2.json"
      rebuilt=$(python3 -c '
import json, sys
r = json.load(open(sys.argv[1]))
print(";".join("%d,%d" % tuple(t["key"]) for s in r["stretches"] for t in s.get("tiles", [])))' "$work/repair.json")
      baseline_args=()
      [[ -f "$work/pass2_baseline.csv" ]] && baseline_args=(--baseline "$work/pass2_baseline.csv")
      "$fleetmap" eval-tiles --dataset "$work/sim_pass2" --trajectory "$work/pass2.csv" --tiles "$rebuilt" \
        "${baseline_args[@]}" --json >"$work/tiles_pass2.json"
      python3 - "$work" <<'PY'
import json, os, sys
w = sys.argv[1]
r = json.load(open(os.path.join(w, "repair.json")))
for s in r["stretches"]:
    for t in s.get("tiles", []):
        tr = t.get("truth", {})
        g = t["gate"]
        state = t.get("confirmation", {}).get("state") or t.get("commit", {}).get("state", "not committed")
        print("tile %4d,%-4d %6d pts  truth %s  compl %s  gate %s %s -> %s" % (
            t["key"][0], t["key"][1], t["points"],
            "%.3f m" % tr["mean_m"] if "mean_m" in tr else "n/a",
            "%.2f" % tr["completeness"] if "completeness" in tr else "n/a",
            "passed" if g["publish"] else "failed", "; ".join(g["reasons"]), state))
        h = t.get("head")
        if h and "heldout" in h:
            ht = h.get("truth", {})
            print("     head v%d truth %s  fit %.3f (rebuild %.3f)  no map near %.3f (rebuild %.3f)  rays seen through %.3f of %d"
                  "  columns seen %.2f  -> %s" % (
                h["version"], "%.3f m" % ht["mean_m"] if "mean_m" in ht else "n/a",
                h["heldout"]["tile_inlier_fraction"], t["heldout"]["tile_inlier_fraction"],
                h["completeness"]["unsupported_fraction"], t["completeness"]["unsupported_fraction"],
                h["free_space"]["violating_fraction"], h["free_space"]["rays"], h["coverage"]["observed_fraction"],
                "confirm" if h["confirm"] else "not confirmed: " + "; ".join(h["reasons"])))
print("repair: %d published, %d confirmed, %d proposed" % (r["published"], len(r.get("confirmed", [])), r["proposed"]))
v = json.load(open(os.path.join(w, "validity2.json")))
flagged = [t for t in v["tiles"] if t.get("flagged")]
print("pass 2 flags: %d %s" % (len(flagged), " ".join("%d,%d (%.3f)" % (t["key"][0], t["key"][1], t["score"]) for t in flagged)))
e = json.load(open(os.path.join(w, "tiles_pass2.json")))
if "sigma_ratio" in e:
    print("pass 2 sigma_h inside %.4f m vs intact %.4f m: ratio %.2f" % (
        e["inside"]["sigma_h_m"], e["intact"]["sigma_h_m"], e["sigma_ratio"]))
if "baseline_inside_ratio" in e:
    b = e["baseline"]
    print("baseline (the undamaged map) sigma_h inside %.4f m vs intact %.4f m: ratio %.2f" % (
        b["inside"]["sigma_h_m"], b["intact"]["sigma_h_m"], b["inside"]["sigma_h_m"] / b["intact"]["sigma_h_m"]))
    print("pass 2 sigma_h inside the rebuilt tiles vs the same tiles undamaged: ratio %.2f" % e["baseline_inside_ratio"])
PY
      ;;
    *) echo "repair_loop: unknown stage $stage" >&2; exit 2 ;;
  esac
done
