#!/usr/bin/env bash
# HTTP benchmark (issue 5): `fleetmap serve` against nginx serving the same
# tile blobs as static files, both on loopback, measured in the same run with
# wrk (64 connections, bounded duration). Prints req/s, p99 and the ratio, and
# fails unless both runs had zero errors.
#
# RUNS rounds, each measuring both servers back to back (the order alternates
# so neither always runs first on a warmer or cooler machine); the summary is
# the median over rounds of req/s, p99 and the per-round ratio.
#
# fleetmap serve gets more workers than wrk has connections: with every
# worker busy it is "under pressure" (docs/operations.md, connection limits)
# and closes each keep-alive connection after its answer.
#
# nginx gets the settings a static tile server would use in production
# (sendfile, open_file_cache, a buffered access log), so the baseline is not
# handicapped; fleetmap serve writes its JSON access log too.
#
#   tools/bench/http_bench.sh [BUILD_DIR]
#   env: DURATION=5s RUNS=3 CONNECTIONS=64 WRK_THREADS=2 SIDE=20 POINTS=5000
#        SERVE_THREADS=96 NGINX_WORKERS=2 SERVE_ARGS="..." (extra `fleetmap serve`
#        options, e.g. "--blob-cache-mb 0 --cache-ttl-ms 0" to measure without
#        the tile cache) KEEP=1 (keep the work dir)
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
build_dir=${1:-${FLEETMAP_BUILD_DIR:-"$repo_root/build"}}
duration=${DURATION:-5s}
runs=${RUNS:-3}
connections=${CONNECTIONS:-64}
wrk_threads=${WRK_THREADS:-2}
side=${SIDE:-20}
points=${POINTS:-5000}
serve_threads=${SERVE_THREADS:-96}
nginx_workers=${NGINX_WORKERS:-2}

fleetmap="$build_dir/tools/fleetmap"
fixture="$build_dir/tools/bench/http_bench_fixture"
for tool in "$fleetmap" "$fixture"; do
  [[ -x "$tool" ]] || { echo "http_bench: missing $tool (build the fleetmap and http_bench_fixture targets)" >&2; exit 2; }
done
for tool in nginx wrk curl; do
  command -v "$tool" >/dev/null || [[ -x /usr/sbin/$tool ]] || { echo "http_bench: $tool not installed (tools/setup.sh)" >&2; exit 2; }
done
nginx_bin=$(command -v nginx || echo /usr/sbin/nginx)

work=$(mktemp -d /tmp/fleetmap_http_bench.XXXXXX)
serve_pid=""
nginx_pid=""
cleanup() {
  [[ -n "$serve_pid" ]] && kill "$serve_pid" 2>/dev/null && wait "$serve_pid" 2>/dev/null || true
  [[ -n "$nginx_pid" ]] && kill "$nginx_pid" 2>/dev/null && wait "$nginx_pid" 2>/dev/null || true
  [[ -n "${KEEP:-}" ]] || rm -rf "$work"
}
trap cleanup EXIT

# A loopback port nothing listens on (a connect to it is refused).
free_port() {
  local p
  for _ in $(seq 1 100); do
    p=$((20000 + RANDOM % 40000))
    if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then echo "$p"; return 0; fi
  done
  return 1
}

wait_ready() {  # URL
  for _ in $(seq 1 200); do
    curl -fsS -o /dev/null "$1" 2>/dev/null && return 0
    sleep 0.05
  done
  echo "http_bench: $1 never became ready" >&2
  return 1
}

"$fixture" "$work" --tiles-per-side "$side" --points "$points"
sample_path=$(awk -F'"' '/^  "/ { print $2; exit }' "$work/paths.lua")

serve_port=$(free_port)
"$fleetmap" serve --db "$work/bench.db" --listen "127.0.0.1:$serve_port" --open-reads \
  --threads "$serve_threads" --access-log "$work/serve_access.log" ${SERVE_ARGS:-} 2>"$work/serve.err" &
serve_pid=$!

nginx_port=$(free_port)
mkdir -p "$work/nginx/logs" "$work/nginx/tmp"
cat >"$work/nginx/nginx.conf" <<NGINX
worker_processes $nginx_workers;
pid $work/nginx/nginx.pid;
error_log $work/nginx/logs/error.log warn;
events { worker_connections 1024; }
http {
  access_log $work/nginx/logs/access.log combined buffer=64k flush=200ms;
  open_file_cache max=10000 inactive=60s;
  client_body_temp_path $work/nginx/tmp;
  proxy_temp_path $work/nginx/tmp;
  fastcgi_temp_path $work/nginx/tmp;
  uwsgi_temp_path $work/nginx/tmp;
  scgi_temp_path $work/nginx/tmp;
  default_type application/octet-stream;
  sendfile on;
  tcp_nopush on;
  keepalive_requests 100000;
  etag on;
  server {
    listen 127.0.0.1:$nginx_port;
    root $work/static;
  }
}
NGINX
"$nginx_bin" -p "$work/nginx" -c "$work/nginx/nginx.conf" -g 'daemon off;' &
nginx_pid=$!

wait_ready "http://127.0.0.1:$serve_port/readyz"
wait_ready "http://127.0.0.1:$nginx_port$sample_path"

# Same bytes from both, or the comparison means nothing.
if ! cmp -s <(curl -fsS "http://127.0.0.1:$serve_port$sample_path") <(curl -fsS "http://127.0.0.1:$nginx_port$sample_path"); then
  echo "http_bench: fleetmap serve and nginx answer $sample_path with different bytes" >&2
  exit 1
fi

# CPU seconds (user + system) the server's processes have used: on a loaded
# machine req/s says how much CPU the server was given, CPU per request what
# a request costs it.
clk_tck=$(getconf CLK_TCK)
cpu_s() {  # PID...
  local ticks=0 p
  for p in "$@"; do
    [[ -r /proc/$p/stat ]] || continue
    ticks=$((ticks + $(awk '{ sub(/^.*\) /, ""); print $12 + $13 }' "/proc/$p/stat")))
  done
  awk -v t="$ticks" -v c="$clk_tck" 'BEGIN { printf "%.3f", t / c }'
}
server_pids() {  # NAME
  if [[ $1 == nginx ]]; then echo "$nginx_pid $(pgrep -P "$nginx_pid" | tr '\n' ' ')"; else echo "$serve_pid"; fi
}

run_wrk() {  # NAME URL
  echo "--- $1: wrk -t$wrk_threads -c$connections -d$duration --latency -s paths.lua $2" >&2
  local pids before after
  pids=$(server_pids "$1")
  # shellcheck disable=SC2086
  before=$(cpu_s $pids)
  wrk -t"$wrk_threads" -c"$connections" -d"$duration" --latency -s "$work/paths.lua" "$2" | tee "$work/$1.wrk" >&2
  # shellcheck disable=SC2086
  after=$(cpu_s $pids)
  awk -v a="$after" -v b="$before" '/ requests in / { printf "%.1f\n", (a - b) * 1e6 / $1 }' "$work/$1.wrk" >"$work/$1.cpu"
}

# wrk prints "Requests/sec:  N", "99%  1.23ms" under --latency, and error lines
# ("Socket errors: ...", "Non-2xx or 3xx responses: N") only when there were any.
rps() { awk '/^Requests\/sec:/ {print $2}' "$work/$1.wrk"; }
p99_ms() {  # wrk's latency with its unit (us, ms, s) -> milliseconds
  awk '$1 == "99%" { v = $2; u = v; sub(/[0-9.]+/, "", u); sub(/[a-z]+$/, "", v);
                     f = (u == "us") ? 0.001 : (u == "s") ? 1000 : 1; printf "%.2f", v * f }' "$work/$1.wrk"
}
errors() { grep -E "Socket errors|Non-2xx" "$work/$1.wrk" || true; }
median() { sort -g | awk '{ a[NR] = $1 } END { if (NR % 2) print a[(NR + 1) / 2]; else printf "%.3f\n", (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }

status=0
: >"$work/rounds.txt"
for round in $(seq 1 "$runs"); do
  if ((round % 2)); then order="nginx fleetmap"; else order="fleetmap nginx"; fi
  for name in $order; do
    if [[ $name == nginx ]]; then run_wrk nginx "http://127.0.0.1:$nginx_port"; else run_wrk fleetmap "http://127.0.0.1:$serve_port"; fi
    e=$(errors "$name")
    if [[ -n "$e" ]]; then
      echo "  ERRORS in $name run $round: $e"
      status=1
    fi
  done
  n_rps=$(rps nginx); f_rps=$(rps fleetmap)
  ratio=$(awk -v a="$f_rps" -v b="$n_rps" 'BEGIN { printf "%.3f", a / b }')
  n_cpu=$(cat "$work/nginx.cpu"); f_cpu=$(cat "$work/fleetmap.cpu")
  echo "$n_rps $(p99_ms nginx) $f_rps $(p99_ms fleetmap) $ratio $n_cpu $f_cpu" >>"$work/rounds.txt"
  printf "round %d: nginx %s req/s p99 %s ms %s us CPU/req | fleetmap %s req/s p99 %s ms %s us CPU/req | ratio %s\n" \
    "$round" "$n_rps" "$(p99_ms nginx)" "$n_cpu" "$f_rps" "$(p99_ms fleetmap)" "$f_cpu" "$ratio"
done

col() { awk -v c="$1" '{ print $c }' "$work/rounds.txt" | median; }
blob_bytes=$(curl -fsS "http://127.0.0.1:$serve_port$sample_path" | wc -c)
echo
echo "http_bench: $((side * side)) tiles x $points points (sample blob $blob_bytes bytes), $connections connections," \
  "$duration x $runs rounds each, loopback, $(nproc) cores shared with wrk, load $(cut -d' ' -f1-3 /proc/loadavg)"
printf "  %-16s %12s req/s   p99 %s ms   %s us CPU/request   (medians over rounds)\n" "nginx (static)" "$(col 1)" \
  "$(col 2)" "$(col 6)"
printf "  %-16s %12s req/s   p99 %s ms   %s us CPU/request\n" "fleetmap serve" "$(col 3)" "$(col 4)" "$(col 7)"
echo "  ratio fleetmap/nginx: median $(col 5), min $(awk '{ print $5 }' "$work/rounds.txt" | sort -g | head -1)," \
  "max $(awk '{ print $5 }' "$work/rounds.txt" | sort -g | tail -1), rounds: $(awk '{ printf "%s ", $5 }' "$work/rounds.txt")" \
  "(issue 22 asks >= 0.7)"
[[ $status -eq 0 ]] && echo "  errors: none"
exit $status
