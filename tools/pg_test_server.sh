#!/usr/bin/env bash
# Starts and stops a throwaway PostgreSQL server for tests. Installs nothing:
# it uses the server binaries of the installed PostgreSQL (Debian package
# postgresql-15, see tools/setup.sh) and ignores any cluster Debian runs.
#
#   eval "$(tools/pg_test_server.sh start)"   # sets FLEETMAP_PG_DIR and FLEETMAP_TEST_PG_URI
#   ... run tests (they read FLEETMAP_TEST_PG_URI) ...
#   tools/pg_test_server.sh stop "$FLEETMAP_PG_DIR"
#
# The server lives in a fresh directory under /tmp and listens only on a unix
# socket inside it, so it never collides with another server or port; it runs
# with fsync off (its data is thrown away). Run as root it runs as the
# `postgres` user (initdb refuses root); otherwise as the calling user.
# `start --uri-file FILE` also writes the URI to FILE.
set -euo pipefail

die() { echo "pg_test_server: $*" >&2; exit 1; }

find_bindir() {
  local d
  for d in "${FLEETMAP_PG_BINDIR:-}" /usr/lib/postgresql/15/bin /usr/lib/postgresql/*/bin; do
    [[ -n "$d" && -x "$d/initdb" && -x "$d/pg_ctl" ]] && { echo "$d"; return; }
  done
  command -v initdb >/dev/null && { dirname "$(readlink -f "$(command -v initdb)")"; return; }
  die "no PostgreSQL server binaries found (install the Debian package postgresql: tools/setup.sh)"
}

run_as_owner() {
  if [[ $(id -u) -eq 0 ]]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

start() {
  local uri_file=""
  if [[ "${1:-}" == "--uri-file" ]]; then uri_file=${2:?--uri-file needs a path}; fi
  local bindir user dir
  bindir=$(find_bindir)
  if [[ $(id -u) -eq 0 ]]; then
    id postgres >/dev/null 2>&1 || die "running as root needs the 'postgres' user (created by the postgresql package)"
    user=postgres
  else
    user=$(id -un)
  fi
  dir=$(mktemp -d /tmp/fleetmap_pg.XXXXXX)
  chmod 755 "$dir"
  [[ $(id -u) -eq 0 ]] && chown postgres: "$dir"
  if ! run_as_owner "$bindir/initdb" -D "$dir/data" -U "$user" --auth=trust -E UTF8 --no-locale --no-sync \
      >"$dir/initdb.log" 2>&1; then
    cat "$dir/initdb.log" >&2
    rm -rf "$dir"
    die "initdb failed"
  fi
  local port=5432  # only names the socket file inside $dir; no TCP listener
  if ! run_as_owner "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 30 \
      -o "-c listen_addresses='' -c unix_socket_directories='$dir' -c port=$port -c fsync=off -c synchronous_commit=off -c full_page_writes=off -c max_connections=200" \
      start >/dev/null; then
    cat "$dir/server.log" >&2 || true
    rm -rf "$dir"
    die "the server did not start"
  fi
  if ! run_as_owner "$bindir/createdb" -h "$dir" -p "$port" -U "$user" fleetmap_test; then
    stop "$dir"
    die "createdb failed"
  fi
  local uri="postgresql:///fleetmap_test?host=$dir&port=$port&user=$user"
  [[ -n "$uri_file" ]] && echo "$uri" >"$uri_file"
  echo "FLEETMAP_PG_DIR=$dir"
  echo "FLEETMAP_TEST_PG_URI='$uri'"
}

stop() {
  local dir=${1:?usage: pg_test_server.sh stop DIR}
  # Only ever remove what start() made.
  [[ "$dir" == /tmp/fleetmap_pg.* && -d "$dir" ]] || die "'$dir' is not a directory made by pg_test_server.sh start"
  if [[ -f "$dir/data/PG_VERSION" ]]; then
    run_as_owner "$(find_bindir)/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  rm -rf "$dir"
}

case "${1:-}" in
  start) shift; start "$@" ;;
  stop) shift; stop "$@" ;;
  *) echo "usage: $0 start [--uri-file FILE] | stop DIR" >&2; exit 2 ;;
esac
