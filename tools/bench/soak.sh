#!/usr/bin/env bash
# Soak benchmark (issue 17): `fleetmap serve` on loopback for DURATION seconds
# under 64 well-behaved connections reading tile blobs (wrk), a robot
# uploading mismatch reports, an operator committing tile versions, and a
# crowd of slow clients that each trickle one header line every 2 s
# (slowloris). Prints the well-behaved clients' errors, /healthz answers,
# and the server's RSS over time; fails when a well-behaved client saw an
# error or /healthz went unanswered.
#
#   tools/bench/soak.sh [BUILD_DIR]
#   env: DURATION=300 CONNECTIONS=64 SLOW_CLIENTS=70 SERVE_THREADS=64 KEEP=1 (keep the work dir)
#        COMMIT_EVERY_S=0.5 (0: no commits, to tell what the writes cost in memory)
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
build_dir=${1:-${FLEETMAP_BUILD_DIR:-"$repo_root/build"}}
fleetmap="$build_dir/tools/fleetmap"
duration=${DURATION:-300}
connections=${CONNECTIONS:-64}
slow_clients=${SLOW_CLIENTS:-70}
serve_threads=${SERVE_THREADS:-64}
commit_every_s=${COMMIT_EVERY_S:-0.5}
[[ -x "$fleetmap" ]] || { echo "soak: build first ($fleetmap missing)" >&2; exit 2; }
for tool in wrk curl python3; do command -v "$tool" >/dev/null || { echo "soak: $tool missing (tools/setup.sh)" >&2; exit 2; }; done

work=$(mktemp -d "${TMPDIR:-/tmp}/fleetmap-soak.XXXXXX")
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  [[ -n "${KEEP:-}" ]] && echo "soak: kept $work" || rm -rf "$work"
}
trap cleanup EXIT

"$fleetmap" import "$repo_root/tests/data/hdl_map/map2.pcd" --db "$work/soak.db" --map soak --origin 35.0,139.0,10 >/dev/null
robot=$("$fleetmap" token add soak-robot --role robot --db "$work/soak.db")
operator=$("$fleetmap" token add soak-operator --role operator --db "$work/soak.db")
"$fleetmap" serve --db "$work/soak.db" --listen 127.0.0.1:0 --threads "$serve_threads" >"$work/access.log" 2>"$work/serve.log" &
server_pid=$!
pids+=("$server_pid")
url=""
for _ in $(seq 100); do
  url=$(sed -n 's|^fleetmap serve: listening on \(http://[^ ]*\).*|\1|p' "$work/serve.log")
  [[ -n "$url" ]] && break
  sleep 0.1
done
[[ -n "$url" ]] || { echo "soak: the server did not start" >&2; cat "$work/serve.log" >&2; exit 1; }
host_port=${url#http://}
tile=$("$fleetmap" tiles ls --db "$work/soak.db" --map soak --json | python3 -c \
  'import json,sys; t=json.load(sys.stdin); t=t.get("tiles",t) if isinstance(t,dict) else t; k=t[0]["key"] if "key" in t[0] else [t[0]["ix"],t[0]["iy"]]; print(f"{k[0]}/{k[1]}")')
blob_path="/api/v1/maps/soak/tiles/$tile/blob"
echo "soak: $url, tile $tile, ${duration} s, $connections readers, $slow_clients slow clients"

# RSS every 5 s.
( while kill -0 "$server_pid" 2>/dev/null; do
    awk '/VmRSS/ {print $2}' "/proc/$server_pid/status" 2>/dev/null >>"$work/rss_kb.txt" || true
    sleep 5
  done ) &
pids+=($!)

# The slowloris crowd: one header line every 2 s each, for the whole run.
python3 - "$host_port" "$slow_clients" "$duration" <<'PY' &
import socket, sys, time
host, port = sys.argv[1].rsplit(":", 1)
n, duration = int(sys.argv[2]), float(sys.argv[3])
socks, end = [], time.time() + duration
def connect():
    try:
        s = socket.create_connection((host, int(port)), timeout=2)
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        socks.append(s)
    except OSError:
        pass
for _ in range(n):
    connect()
while time.time() < end:
    for s in list(socks):
        try:
            s.sendall(b"X-Slow: 1\r\n")
        except OSError:  # the server cut it: open another, as an attacker would
            socks.remove(s)
            connect()
    time.sleep(2)
PY
pids+=($!)

# A robot uploading a batch of reports every 0.2 s, an operator committing
# the tile's head again every 0.5 s, /healthz every second.
python3 - "$url" "$robot" "$operator" "$tile" "$duration" "$work" "$commit_every_s" <<'PY' &
import json, sys, time, urllib.request, urllib.error
url, robot, operator, tile, duration, work = sys.argv[1:7]
commit_every_s = float(sys.argv[7])
ix, iy = (int(v) for v in tile.split("/"))
end = time.time() + float(duration)
stats = {"reports_ok": 0, "reports_failed": 0, "commits_ok": 0, "commits_conflict": 0, "commits_failed": 0,
         "healthz_ok": 0, "healthz_failed": 0, "healthz_max_s": 0.0}
def call(method, path, token=None, body=None, ctype=None, timeout=5):
    req = urllib.request.Request(url + path, data=body, method=method)
    if token: req.add_header("Authorization", "Bearer " + token)
    if ctype: req.add_header("Content-Type", ctype)
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return r.status, r.read(), r.headers
n, next_report, next_commit, next_health = 0, 0.0, 0.0, 0.0
while time.time() < end:
    now = time.time()
    if now >= next_report:
        next_report = now + 0.2
        batch = [{"report_uid": f"soak/{n}/{k}", "ix": ix, "iy": iy, "observed_unix_ms": int(now * 1000),
                  "tile_version": 1, "points_in_tile": 500, "inlier_ratio": 0.95, "unexplained_ratio": 0.01,
                  "free_space_violation_ratio": 0.0} for k in range(5)]
        n += 1
        try:
            call("POST", "/api/v1/maps/soak/reports", robot, json.dumps({"reports": batch}).encode(), "application/json")
            stats["reports_ok"] += 1
        except (urllib.error.URLError, OSError):
            stats["reports_failed"] += 1
    if commit_every_s > 0 and now >= next_commit:
        next_commit = now + commit_every_s
        try:
            _, blob, headers = call("GET", f"/api/v1/maps/soak/tiles/{ix}/{iy}/blob", operator)
            version = headers.get("X-Fleetmap-Version") or headers.get("X-Tile-Version")
            query = f"?based_on_version={version}&state=published&message=soak" if version else "?state=published"
            call("POST", f"/api/v1/maps/soak/tiles/{ix}/{iy}/versions{query}", operator, blob, "application/octet-stream")
            stats["commits_ok"] += 1
        except urllib.error.HTTPError as e:
            stats["commits_conflict" if e.code == 409 else "commits_failed"] += 1
        except (urllib.error.URLError, OSError):
            stats["commits_failed"] += 1
    if now >= next_health:
        next_health = now + 1.0
        t0 = time.time()
        try:
            call("GET", "/healthz", timeout=2)
            stats["healthz_ok"] += 1
            stats["healthz_max_s"] = max(stats["healthz_max_s"], time.time() - t0)
        except (urllib.error.URLError, OSError):
            stats["healthz_failed"] += 1
    time.sleep(0.02)
json.dump(stats, open(work + "/writers.json", "w"))
PY
writers_pid=$!
pids+=("$writers_pid")

wrk -t 2 -c "$connections" -d "${duration}s" --latency -H "Authorization: Bearer $robot" "$url$blob_path" >"$work/wrk.txt" 2>&1 || true
wait "$writers_pid" || true

cat "$work/wrk.txt"
python3 - "$work" <<'PY'
import json, sys
work = sys.argv[1]
w = json.load(open(work + "/writers.json"))
rss = [int(x) for x in open(work + "/rss_kb.txt").read().split()]
wrk = open(work + "/wrk.txt").read()
errors = 0
for line in wrk.splitlines():
    line = line.strip()
    if line.startswith("Non-2xx or 3xx responses:"): errors += int(line.split(":")[1])
    if line.startswith("Socket errors:"):
        errors += sum(int(p.split()[1]) for p in line.split(":", 1)[1].split(","))
print(f"soak: writers {w}")
print(f"soak: wrk errors {errors}")
q = len(rss) // 4 or 1
print(f"soak: server RSS MB first {rss[0]/1024:.0f}, max {max(rss)/1024:.0f}, median of first quarter "
      f"{sorted(rss[:q])[q//2]/1024:.0f}, of last quarter {sorted(rss[-q:])[q//2]/1024:.0f}")
bad = errors > 0 or w["reports_failed"] > 0 or w["commits_failed"] > 0 or w["healthz_failed"] > 0
sys.exit(1 if bad else 0)
PY
