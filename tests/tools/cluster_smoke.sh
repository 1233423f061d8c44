#!/usr/bin/env bash
# tools/cluster.sh end to end, small: a PostgreSQL primary and hot standby,
# two `fleetmap serve` processes and nginx; a few seconds of `fleetmap
# loadtest` through nginx during which one server is killed and then the
# standby stopped, after which the invariants must hold (no acknowledged
# write lost) and the primary's processes were sampled; the nginx cache answers a
# repeated immutable version blob GET (X-Cache-Status HIT) with
# Cache-Control immutable and the content hash as ETag; the standby streams;
# reads go to the standby, a client's commit is read back through it by
# revision, and reads fall back to the primary once the standby stopped.
# Skips (exit 77) only when nginx or the PostgreSQL server binaries are absent.
#   cluster_smoke.sh FLEETMAP_BINARY REPO_ROOT
set -euo pipefail
fleetmap=${1:?fleetmap binary}
repo_root=${2:?repo root}
command -v nginx >/dev/null || [[ -x /usr/sbin/nginx ]] || { echo "SKIP: nginx is not installed (tools/setup.sh)"; exit 77; }
ls /usr/lib/postgresql/*/bin/pg_basebackup >/dev/null 2>&1 || [[ -n "${FLEETMAP_PG_BINDIR:-}" ]] ||
  { echo "SKIP: PostgreSQL server binaries are not installed (tools/setup.sh)"; exit 77; }
export FLEETMAP="$fleetmap"
export FLEETMAP_CLUSTER_DIR
FLEETMAP_CLUSTER_DIR=$(mktemp -d /tmp/fleetmap-cluster-test.XXXXXX)
rmdir "$FLEETMAP_CLUSTER_DIR"
work=$(mktemp -d /tmp/fleetmap-cluster-work.XXXXXX)
cleanup() {
  "$repo_root/tools/cluster.sh" down >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "cluster_smoke: $*" >&2; exit 1; }

"$fleetmap" import "$repo_root/tests/data/hdl_map/map2.pcd" --db "$work/m.db" --map district --origin 35.0,139.0,10 >/dev/null
"$repo_root/tools/cluster.sh" up --import "$work/m.db" >/dev/null
source "$FLEETMAP_CLUSTER_DIR/env"
robot=$("$fleetmap" token add c-robot --role robot --db "$CLUSTER_PRIMARY_URI" 2>/dev/null)
operator=$("$fleetmap" token add c-operator --role operator --db "$CLUSTER_PRIMARY_URI" 2>/dev/null)

# The blob cache in front of immutable version URLs.
auth=(-H "Authorization: Bearer $robot")
read -r ix iy version < <(curl -sf "${auth[@]}" "$CLUSTER_URL/api/v1/maps/district/overview" |
  python3 -c 'import json,sys; j=json.load(sys.stdin); print(j["ix"][0], j["iy"][0], j["version"][0])')
blob="$CLUSTER_URL/api/v1/maps/district/tiles/$ix/$iy/versions/$version/blob"
curl -sf -o /dev/null "${auth[@]}" "$blob"
headers=$(curl -sf -o "$work/blob" -D - "${auth[@]}" "$blob" | tr -d '\r')
grep -qi '^X-Cache-Status: HIT' <<<"$headers" || fail "second GET of $blob was not a cache hit: $headers"
grep -qi '^Cache-Control: .*immutable' <<<"$headers" || fail "no Cache-Control immutable: $headers"
etag=$(sed -n 's/^[Ee][Tt][Aa][Gg]: "\(.*\)"/\1/p' <<<"$headers")
[[ "$etag" == "$(sha256sum "$work/blob" | cut -d' ' -f1)" ]] || fail "ETag $etag is not the blob's SHA-256"

# Reads come from the standby; a client that sends back its commit's
# revision (X-Fleetmap-Min-Revision) reads that commit, whatever the lag.
h=$(curl -sf -D - -o /dev/null "${auth[@]}" "$CLUSTER_URL/api/v1/maps/district" | tr -d '\r')
grep -qi '^X-Fleetmap-Read-From: replica' <<<"$h" || fail "reads do not go to the standby: $h"
op_auth=(-H "Authorization: Bearer $operator")
head=$version
for _ in 1 2 3 4 5; do
  h=$(curl -sf -D - -o /dev/null "${op_auth[@]}" -H 'Content-Type: application/octet-stream' --data-binary "@$work/blob" \
    "$CLUSTER_URL/api/v1/maps/district/tiles/$ix/$iy/versions?based_on_version=$head" | tr -d '\r')
  revision=$(sed -n 's/^[Xx]-[Ff]leetmap-[Rr]evision: //p' <<<"$h")
  [[ -n "$revision" ]] || fail "a commit answered without X-Fleetmap-Revision: $h"
  head=$((head + 1))
  seen=$(curl -sf "${op_auth[@]}" -H "X-Fleetmap-Min-Revision: $revision" "$CLUSTER_URL/api/v1/maps/district/tiles/$ix/$iy" |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["version"])')
  [[ "$seen" == "$head" ]] || fail "committed v$head at revision $revision, then read v$seen"
done

status=$("$repo_root/tools/cluster.sh" status)
grep -q "standby in recovery: t" <<<"$status" || fail "the standby is not in recovery: $status"
grep -q "streaming" <<<"$status" || fail "the standby does not stream from the primary: $status"
echo "cluster_smoke: the standby streams"

# Load through nginx; one server dies two seconds in, the standby stops at
# four: the invariants must hold, reads having come from both stores.
read -r first_pid second_pid <<<"$CLUSTER_SERVE_PIDS"
"$fleetmap" loadtest --server "$CLUSTER_URL" --map district --robots 6 --operators 2 --duration 6 --workers 4 \
  --feed-period 1 --commit-period 0.3 --hot-tiles 2 --robot-token "$robot" --operator-token "$operator" \
  --server-pid "$second_pid" --db-pid "$CLUSTER_PRIMARY_PID" --json >"$work/report.json" &
load=$!
sleep 2
kill -9 "$first_pid"
sleep 2
if [[ $(id -u) -eq 0 ]]; then as_pg=(runuser -u postgres --); else as_pg=(); fi
"${as_pg[@]}" "$CLUSTER_PG_BINDIR/pg_ctl" -D "$FLEETMAP_CLUSTER_DIR/standby" -m fast -w stop >/dev/null
wait "$load" || { cat "$work/report.json" >&2; fail "loadtest failed (invariants violated?)"; }
python3 - "$work/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
served = r.get("reads_served_by", {})
db = (r.get("databases") or [None])[0]
if (not r["invariants_hold"] or r["commits"]["acknowledged"] == 0 or r["reports_acknowledged"] == 0
        or served.get("replica", 0) == 0 or served.get("primary", 0) == 0
        or db is None or db["processes_peak"] < 2 or db["cpu_s"] <= 0):
    print(json.dumps(r, indent=1), file=sys.stderr)
    sys.exit(1)
print("cluster_smoke: invariants hold with one server killed and the standby stopped; %d commits, %d reports "
      "acknowledged; reads %s; primary %d processes, %.2f CPU s" %
      (r["commits"]["acknowledged"], r["reports_acknowledged"], served, db["processes_peak"], db["cpu_s"]))
PY
status=$("$repo_root/tools/cluster.sh" status)
grep -q "serve 1 .*not running" <<<"$status" || fail "status does not show the killed server: $status"
echo "cluster_smoke: status shows the killed server"

# With the standby stopped (during the load above): reads go to the primary.
from=""
for _ in 1 2 3 4 5 6 7 8 9 10; do
  h=$(curl -s -D - -o /dev/null "${auth[@]}" "$CLUSTER_URL/api/v1/maps/district" | tr -d '\r')
  from=$(sed -n 's/^[Xx]-[Ff]leetmap-[Rr]ead-[Ff]rom: //p' <<<"$h")
  grep -q '^HTTP/1.1 200' <<<"$h" && [[ "$from" == primary ]] && break
  sleep 0.3
done
[[ "$from" == primary ]] || fail "with the standby stopped, reads are not served by the primary: $h"
echo "cluster_smoke: reads follow their commits on the standby and fall back to the primary without it"
