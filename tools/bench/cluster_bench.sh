#!/usr/bin/env bash
# Cluster benchmark (issue 22) on tools/cluster.sh with STORE imported:
#  1. one immutable version blob: GET through the nginx cache, from one
#     `fleetmap serve` directly, and from nginx serving the same bytes as a
#     static file (wrk, 64 connections, DURATION each, same run);
#  2. a 60 m window query on one server, idle (wrk);
#  3. `fleetmap loadtest` through nginx with ROBOTS robots for LOAD_S seconds,
#     sampling the second server and both PostgreSQL servers (postmaster and
#     backends), with a fault a third of the way in: FAULT=serve kills one
#     server (KILL=1 is the same), FAULT=standby stops the standby
#     (pg_ctl stop -m fast), FAULT=primary restarts the primary
#     (pg_ctl restart -m fast; its CPU is then not reported: new pid).
#
#   tools/bench/cluster_bench.sh STORE.db MAP
#   env: DURATION=10s ROBOTS=100 LOAD_S=30 OPERATORS=4 WORKERS=32 FAULT=none
#        SKIP_WRK=1 (only the loadtest)
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
store=${1:?store (SQLite file)}
map=${2:?map name}
fleetmap=${FLEETMAP:-$repo_root/build/tools/fleetmap}
duration=${DURATION:-10s}
export FLEETMAP="$fleetmap" FLEETMAP_CLUSTER_DIR
FLEETMAP_CLUSTER_DIR=$(mktemp -u /tmp/fleetmap-cluster-bench.XXXXXX)
work=$(mktemp -d /tmp/fleetmap-cluster-bench-work.XXXXXX)
chmod 755 "$work"  # nginx workers run as an unprivileged user
static_pid=""
cleanup() {
  [[ -n "$static_pid" ]] && kill "$static_pid" 2>/dev/null || true
  "$repo_root/tools/cluster.sh" down >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
"$repo_root/tools/cluster.sh" up --import "$store" >/dev/null
source "$FLEETMAP_CLUSTER_DIR/env"
robot=$("$fleetmap" token add bench-robot --role robot --db "$CLUSTER_PRIMARY_URI" 2>/dev/null)
operator=$("$fleetmap" token add bench-operator --role operator --db "$CLUSTER_PRIMARY_URI" 2>/dev/null)
serve1=$(cat "$FLEETMAP_CLUSTER_DIR/serve1.url")

read -r ix iy version < <(curl -sf -H "Authorization: Bearer $robot" "$CLUSTER_URL/api/v1/maps/$map/overview" |
  python3 -c 'import json,sys; j=json.load(sys.stdin); print(j["ix"][0], j["iy"][0], j["version"][0])')
path="/api/v1/maps/$map/tiles/$ix/$iy/versions/$version/blob"
mkdir -p "$work/static$(dirname "$path")" "$work/nginx/tmp"
curl -sf -H "Authorization: Bearer $robot" -o "$work/static$path" "$serve1$path"
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cat >"$work/nginx/nginx.conf" <<NGINX
worker_processes 2;
pid $work/nginx/nginx.pid;
error_log $work/nginx/error.log warn;
events { worker_connections 4096; }
http {
  access_log off;
  client_body_temp_path $work/nginx/tmp;
  proxy_temp_path $work/nginx/tmp;
  fastcgi_temp_path $work/nginx/tmp;
  uwsgi_temp_path $work/nginx/tmp;
  scgi_temp_path $work/nginx/tmp;
  default_type application/octet-stream;
  sendfile on;
  tcp_nopush on;
  open_file_cache max=1000;
  keepalive_requests 100000;
  server { listen 127.0.0.1:$port; root $work/static; }
}
NGINX
"$(command -v nginx || echo /usr/sbin/nginx)" -p "$work/nginx" -c "$work/nginx/nginx.conf" -g 'daemon off;' &
static_pid=$!
sleep 0.5
curl -sf -o /dev/null -H "Authorization: Bearer $robot" "$CLUSTER_URL$path"  # fill the cache
bytes=$(stat -c %s "$work/static$path")
echo "blob $path: $bytes bytes; machine load: $(cut -d' ' -f1-3 /proc/loadavg)"
rps() {  # NAME URL [HEADER]
  local out
  out=$(wrk -t2 -c64 -d"$duration" --latency ${3:+-H "$3"} "$2")
  grep -qE "Non-2xx|Socket errors" <<<"$out" && { echo "$1: errors: $out" >&2; return 1; }
  printf '%-22s %10s req/s  p99 %s\n' "$1" "$(awk '/^Requests\/sec:/ {print $2}' <<<"$out")" \
    "$(awk '$1 == "99%" {print $2}' <<<"$out")"
}
if [[ "${SKIP_WRK:-0}" != 1 ]]; then
  rps "nginx static file" "http://127.0.0.1:$port$path"
  rps "nginx blob cache" "$CLUSTER_URL$path" "Authorization: Bearer $robot"
  rps "fleetmap serve alone" "$serve1$path" "Authorization: Bearer $robot"
  rps "window query 60 m" "$serve1/api/v1/maps/$map/tiles?x=$(( ix * 20 + 10 ))&y=$(( iy * 20 + 10 ))&radius_m=60" \
    "Authorization: Bearer $robot"
fi

read -r first_pid second_pid <<<"$CLUSTER_SERVE_PIDS"
"$fleetmap" loadtest --server "$CLUSTER_URL" --map "$map" --robots "${ROBOTS:-100}" --operators "${OPERATORS:-4}" \
  --duration "${LOAD_S:-30}" --workers "${WORKERS:-32}" --robot-token "$robot" --operator-token "$operator" \
  --server-pid "$second_pid" --db-pid "$CLUSTER_PRIMARY_PID" --db-pid "$CLUSTER_STANDBY_PID" ${JSON:+--json} &
load=$!
fault=${FAULT:-none}
[[ "${KILL:-0}" == 1 ]] && fault=serve
if [[ "$fault" != none ]]; then
  sleep $(( ${LOAD_S:-30} / 3 ))
  if [[ $(id -u) -eq 0 ]]; then as_pg=(runuser -u postgres --); else as_pg=(); fi
  case $fault in
    serve) kill -9 "$first_pid"; echo "fault: killed server 1 (pid $first_pid)" >&2 ;;
    standby) "${as_pg[@]}" "$CLUSTER_PG_BINDIR/pg_ctl" -D "$FLEETMAP_CLUSTER_DIR/standby" -m fast -w stop >/dev/null
      echo "fault: stopped the standby" >&2 ;;
    primary) "${as_pg[@]}" "$CLUSTER_PG_BINDIR/pg_ctl" -D "$FLEETMAP_CLUSTER_DIR/primary" -m fast -w restart >/dev/null
      echo "fault: restarted the primary" >&2 ;;
    *) echo "unknown FAULT=$fault" >&2 ;;
  esac
fi
wait "$load"
