#!/usr/bin/env bash
# A fleetmap cluster on one machine, for tests and benchmarks (issue 22):
# a PostgreSQL primary and a streaming-replication hot standby (Debian's
# postgresql packages, throwaway data directories made with initdb and
# pg_basebackup -R), SERVERS `fleetmap serve` processes on the primary, and
# nginx in front (tools/cluster/nginx.conf: load balancing, passive health
# checks, a cache for immutable version blobs).
#
#   tools/cluster.sh up [--import STORE.db] [--servers N]   prints the cluster's settings
#   tools/cluster.sh status
#   tools/cluster.sh down
#
# State lives in $FLEETMAP_CLUSTER_DIR (default /tmp/fleetmap-cluster); `up`
# writes $FLEETMAP_CLUSTER_DIR/env (URL, PG URIs, pids) for scripts to source.
# Everything listens on loopback or on unix sockets inside that directory.
# The postmasters' pids (CLUSTER_PRIMARY_PID, CLUSTER_STANDBY_PID) are for
# `fleetmap loadtest --db-pid`; a restarted node gets a new one.
# --import copies an SQLite store into the primary with `fleetmap migrate`.
#
# The servers write to the primary and read from the standby, with
# read-your-writes by map revision (X-Fleetmap-Min-Revision; docs/scale.md);
# READ_REPLICA=0 makes them read from the primary too.
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
fleetmap=${FLEETMAP:-$repo_root/build/tools/fleetmap}
dir=${FLEETMAP_CLUSTER_DIR:-/tmp/fleetmap-cluster}
die() { echo "cluster: $*" >&2; exit 1; }

pg_bindir() {
  local d
  for d in "${FLEETMAP_PG_BINDIR:-}" /usr/lib/postgresql/15/bin /usr/lib/postgresql/*/bin; do
    [[ -n "$d" && -x "$d/initdb" && -x "$d/pg_basebackup" ]] && { echo "$d"; return; }
  done
  die "no PostgreSQL server binaries (install the Debian package postgresql: tools/setup.sh)"
}

as_pg() {  # initdb and the server refuse to run as root
  if [[ $(id -u) -eq 0 ]]; then runuser -u postgres -- "$@"; else "$@"; fi
}

free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

pg_user() { if [[ $(id -u) -eq 0 ]]; then echo postgres; else id -un; fi; }

up() {
  local import="" servers=2
  while [[ $# -gt 0 ]]; do
    case $1 in
      --import) import=${2:?--import needs a store}; shift 2 ;;
      --servers) servers=${2:?--servers needs a count}; shift 2 ;;
      *) die "unknown option $1" ;;
    esac
  done
  [[ -e "$dir/env" ]] && die "a cluster is already up in $dir (tools/cluster.sh down first)"
  command -v nginx >/dev/null || [[ -x /usr/sbin/nginx ]] || die "nginx is not installed (tools/setup.sh)"
  [[ -x "$fleetmap" ]] || die "no fleetmap binary at $fleetmap (build it, or set FLEETMAP)"
  local bin user
  bin=$(pg_bindir)
  user=$(pg_user)
  mkdir -p "$dir/nginx/tmp" "$dir/nginx/cache" "$dir/logs"
  chmod 755 "$dir"
  [[ $(id -u) -eq 0 ]] && chown -R postgres: "$dir"

  # The primary: WAL for one standby; unix socket only.
  as_pg "$bin/initdb" -D "$dir/primary" -U "$user" --auth=trust -E UTF8 --no-locale --no-sync >"$dir/logs/initdb.log" 2>&1 ||
    { cat "$dir/logs/initdb.log" >&2; die "initdb failed"; }
  local pg_opts="-c listen_addresses='' -c unix_socket_directories='$dir' -c max_connections=300"
  pg_opts+=" -c wal_level=replica -c max_wal_senders=4 -c hot_standby=on -c synchronous_commit=on"
  as_pg "$bin/pg_ctl" -D "$dir/primary" -l "$dir/logs/primary.log" -w -t 30 -o "$pg_opts -c port=5432" start >/dev/null ||
    { cat "$dir/logs/primary.log" >&2; die "the primary did not start"; }
  as_pg "$bin/createdb" -h "$dir" -p 5432 -U "$user" fleetmap
  # The standby: a base backup that follows the primary (-R writes its
  # primary_conninfo and standby.signal).
  as_pg "$bin/pg_basebackup" -h "$dir" -p 5432 -U "$user" -D "$dir/standby" -R -X stream --checkpoint=fast >"$dir/logs/basebackup.log" 2>&1 ||
    { cat "$dir/logs/basebackup.log" >&2; die "pg_basebackup failed"; }
  as_pg "$bin/pg_ctl" -D "$dir/standby" -l "$dir/logs/standby.log" -w -t 30 -o "$pg_opts -c port=5433" start >/dev/null ||
    { cat "$dir/logs/standby.log" >&2; die "the standby did not start"; }

  local primary_uri="postgresql:///fleetmap?host=$dir&port=5432&user=$user"
  local standby_uri="postgresql:///fleetmap?host=$dir&port=5433&user=$user"
  if [[ -n "$import" ]]; then
    "$fleetmap" migrate --from "$import" --to "$primary_uri" >"$dir/logs/migrate.log" 2>&1 ||
      { cat "$dir/logs/migrate.log" >&2; die "import failed"; }
  fi

  source "$repo_root/tools/serve_helpers.sh"
  local upstreams="" serve_pids="" i
  for i in $(seq "$servers"); do
    local replica_args=()
    [[ "${READ_REPLICA:-1}" == 1 ]] && replica_args=(--read-replica "$standby_uri")
    start_fleetmap_serve "$fleetmap" "$dir/logs/serve$i.log" --db "$primary_uri" "${replica_args[@]}" \
      --listen 127.0.0.1:0 --threads "${SERVE_THREADS:-64}" --access-log off || die "server $i did not start"
    upstreams+="    server ${SERVE_URL#http://} max_fails=2 fail_timeout=3s;"$'\n'
    serve_pids+="$SERVE_PID "
    echo "$SERVE_URL" >"$dir/serve$i.url"
  done
  local port
  port=$(free_port)
  python3 - "$repo_root/tools/cluster/nginx.conf" "$dir/nginx/nginx.conf" "$dir" "$port" "$upstreams" <<'PY'
import sys
src, dst, d, port, upstreams = sys.argv[1:]
text = open(src).read().replace("@DIR@", d).replace("@PORT@", port).replace("@UPSTREAMS@", upstreams.rstrip("\n"))
open(dst, "w").write(text)
PY
  "$(command -v nginx || echo /usr/sbin/nginx)" -p "$dir/nginx" -c "$dir/nginx/nginx.conf" -e "$dir/nginx/error.log" ||
    die "nginx did not start"
  cat >"$dir/env" <<ENV
CLUSTER_URL=http://127.0.0.1:$port
CLUSTER_PRIMARY_URI='$primary_uri'
CLUSTER_STANDBY_URI='$standby_uri'
CLUSTER_SERVE_PIDS='$serve_pids'
CLUSTER_PG_BINDIR=$bin
CLUSTER_PRIMARY_PID=$(head -1 "$dir/primary/postmaster.pid")
CLUSTER_STANDBY_PID=$(head -1 "$dir/standby/postmaster.pid")
ENV
  cat "$dir/env"
}

status() {
  [[ -e "$dir/env" ]] || { echo "cluster: down"; return 1; }
  source "$dir/env"
  echo "cluster: $CLUSTER_URL"
  local pid i=1
  for pid in $CLUSTER_SERVE_PIDS; do
    local url
    url=$(cat "$dir/serve$i.url")
    if kill -0 "$pid" 2>/dev/null; then
      echo "serve $i (pid $pid, $url): readyz $(curl -s -o /dev/null -w '%{http_code}' "$url/readyz")"
    else
      echo "serve $i (pid $pid, $url): not running"
    fi
    i=$((i + 1))
  done
  echo "nginx: readyz $(curl -s -o /dev/null -w '%{http_code}' "$CLUSTER_URL/readyz")"
  echo "replication (on the primary):"
  as_pg "$CLUSTER_PG_BINDIR/psql" -h "$dir" -p 5432 -d fleetmap -U "$(pg_user)" -Atc \
    "SELECT application_name || ' ' || state || ' replay_lag=' || COALESCE(replay_lag::text, '0') FROM pg_stat_replication" || true
  echo "standby in recovery: $(as_pg "$CLUSTER_PG_BINDIR/psql" -h "$dir" -p 5433 -d fleetmap -U "$(pg_user)" -Atc 'SELECT pg_is_in_recovery()' || echo unreachable)"
}

down() {
  [[ -d "$dir" ]] || { echo "cluster: nothing in $dir"; return 0; }
  if [[ -e "$dir/env" ]]; then
    source "$dir/env"
    local pid
    for pid in $CLUSTER_SERVE_PIDS; do kill "$pid" 2>/dev/null || true; done
  fi
  [[ -e "$dir/nginx/nginx.pid" ]] && kill "$(cat "$dir/nginx/nginx.pid")" 2>/dev/null || true
  local bin
  bin=$(pg_bindir)
  for node in standby primary; do
    [[ -d "$dir/$node" ]] && as_pg "$bin/pg_ctl" -D "$dir/$node" -m fast -w -t 30 stop >/dev/null 2>&1 || true
  done
  rm -rf "$dir"
  echo "cluster: down"
}

case "${1:-}" in
  up) shift; up "$@" ;;
  status) status ;;
  down) down ;;
  *) echo "usage: tools/cluster.sh up [--import STORE.db] [--servers N] | status | down" >&2; exit 2 ;;
esac
