# Sourced by scripts that start `fleetmap serve` (tests, benchmarks,
# tools/cluster.sh). Not executable on its own.
#
#   start_fleetmap_serve FLEETMAP LOG_FILE [serve options...]
# starts the server in the background with --listen 127.0.0.1:PORT (0 in the
# options for any free port) and waits until it prints its address; sets
# SERVE_PID and SERVE_URL, or returns 1 with the log on stderr.

start_fleetmap_serve() {
  local fleetmap=$1 log=$2
  shift 2
  "$fleetmap" serve "$@" >/dev/null 2>"$log" &
  SERVE_PID=$!
  SERVE_URL=""
  local _
  for _ in $(seq 200); do
    SERVE_URL=$(sed -n 's|^fleetmap serve: listening on \(http://[^ ]*\).*|\1|p' "$log")
    [[ -n "$SERVE_URL" ]] && return 0
    kill -0 "$SERVE_PID" 2>/dev/null || break
    sleep 0.1
  done
  echo "fleetmap serve did not start:" >&2
  cat "$log" >&2
  return 1
}
