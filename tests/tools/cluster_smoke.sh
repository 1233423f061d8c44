#!/usr/bin/env bash
# tools/cluster.sh end to end, small: a PostgreSQL primary and hot standby,
# two `fleetmap serve` processes and nginx; a few seconds of `fleetmap
# loadtest` through nginx during which one server is killed, after which the
# invariants must hold (no acknowledged write lost); the nginx cache answers a
# repeated immutable version blob GET (X-Cache-Status HIT) with
# Cache-Control immutable and the content hash as ETag; the standby streams.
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

# Load through nginx; one server dies two seconds in.
read -r first_pid second_pid <<<"$CLUSTER_SERVE_PIDS"
"$fleetmap" loadtest --server "$CLUSTER_URL" --map district --robots 6 --operators 2 --duration 6 --workers 4 \
  --feed-period 1 --commit-period 0.3 --hot-tiles 2 --robot-token "$robot" --operator-token "$operator" \
  --server-pid "$second_pid" --json >"$work/report.json" &
load=$!
sleep 2
kill -9 "$first_pid"
wait "$load" || { cat "$work/report.json" >&2; fail "loadtest failed (invariants violated?)"; }
python3 - "$work/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
if not r["invariants_hold"] or r["commits"]["acknowledged"] == 0 or r["reports_acknowledged"] == 0:
    print(json.dumps(r, indent=1), file=sys.stderr)
    sys.exit(1)
print("cluster_smoke: invariants hold with one server killed; %d commits, %d reports acknowledged" %
      (r["commits"]["acknowledged"], r["reports_acknowledged"]))
PY
status=$("$repo_root/tools/cluster.sh" status)
grep -q "standby in recovery: t" <<<"$status" || fail "the standby is not in recovery: $status"
grep -q "streaming" <<<"$status" || fail "the standby does not stream from the primary: $status"
grep -q "serve 1 .*not running" <<<"$status" || fail "status does not show the killed server: $status"
echo "cluster_smoke: the standby streams; status shows the killed server"
