#!/usr/bin/env bash
# A tiny `fleetmap loadtest` against a real `fleetmap serve` on SQLite: a few
# robots and two operators on shared tiles for a few seconds, then the
# invariants read back from the server (tools/cmd_loadtest.cpp). Fails if any
# invariant is violated, or if the run did not exercise what it checks
# (acknowledged commits and reports, 409s for stale commits, feed polls).
#   loadtest_smoke.sh FLEETMAP_BINARY REPO_ROOT
set -euo pipefail
fleetmap=${1:?fleetmap binary}
repo_root=${2:?repo root}
work=$(mktemp -d "${TMPDIR:-/tmp}/fleetmap-loadtest.XXXXXX")
server_pid=""
cleanup() {
  [[ -n "$server_pid" ]] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

"$fleetmap" import "$repo_root/tests/data/hdl_map/map2.pcd" --db "$work/m.db" --map district --origin 35.0,139.0,10 >/dev/null
robot=$("$fleetmap" token add lt-robot --role robot --db "$work/m.db")
operator=$("$fleetmap" token add lt-operator --role operator --db "$work/m.db")
source "$repo_root/tools/serve_helpers.sh"
start_fleetmap_serve "$fleetmap" "$work/serve.log" --db "$work/m.db" --listen 127.0.0.1:0 --threads 16 --access-log off
server_pid=$SERVE_PID
url=$SERVE_URL

"$fleetmap" loadtest --server "$url" --map district --robots 6 --operators 2 --duration 4 --workers 4 \
  --feed-period 1 --commit-period 0.3 --hot-tiles 2 --robot-token "$robot" --operator-token "$operator" \
  --server-pid "$server_pid" --json >"$work/report.json"
[[ -n "${LOADTEST_REPORT:-}" ]] && cp "$work/report.json" "$LOADTEST_REPORT"
python3 - "$work/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
def need(ok, what):
    if not ok:
        print("loadtest_smoke: " + what, file=sys.stderr)
        print(json.dumps(r, indent=1), file=sys.stderr)
        sys.exit(1)
need(r["invariants_hold"] and not r["violations"], "invariants violated")
need(r["commits"]["acknowledged"] > 0, "no commit was acknowledged")
need(r["commits"]["stale_sent"] > 0, "no stale commit was sent")
need(r["commits"]["conflicts_409"] >= r["commits"]["stale_sent"], "stale commits did not all get 409")
need(r["reports_acknowledged"] > 0, "no report was acknowledged")
need(r["routes"]["changes"]["count"] > 0 and r["routes"]["window_query"]["count"] > 0, "robots did not poll")
need(r["revisions"]["end"] > r["revisions"]["start"], "no publication reached the change feed")
need(r["server"]["rss_mib_peak"] > 0, "server RSS not sampled")
print("loadtest_smoke: invariants hold; %d requests, %d commits, %d reports" %
      (r["requests"], r["commits"]["acknowledged"], r["reports_acknowledged"]))
PY
