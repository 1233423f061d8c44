#!/usr/bin/env bash
# Builds the fuzz targets of tests/fuzz with clang, libFuzzer and
# AddressSanitizer (-DFLEETMAP_FUZZ=ON, in build-fuzz/) and runs each for
# SECONDS seconds on a copy of its seed corpus. A crash leaves its input in
# build-fuzz/fuzz-findings/NAME/; copy it into tests/fuzz/corpus/NAME/ once
# fixed, so the normal build's ctest replays it for good.
#   tools/fuzz.sh [SECONDS per target, default 60] [target names...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(json_body tile_codec pcd_reader ply_reader kitti_reader dataset_reader mcap_reader velodyne_packet nmea)

launcher=()
command -v ccache > /dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang \
  -DCMAKE_CXX_COMPILER=clang++ -DFLEETMAP_FUZZ=ON -DFLEETMAP_BUILD_BENCHMARKS=OFF "${launcher[@]}" > /dev/null
names=()
for t in "${targets[@]}"; do names+=("${t}_fuzz"); done
cmake --build build-fuzz --target "${names[@]}" -j "${FUZZ_JOBS:-2}"

status=0
for t in "${targets[@]}"; do
  work="build-fuzz/fuzz-corpus/$t" findings="build-fuzz/fuzz-findings/$t"
  mkdir -p "$work" "$findings"
  cp -n tests/fuzz/corpus/"$t"/* "$work"/ 2> /dev/null || true
  rm -f "$work/SOURCE"
  echo "== $t: ${seconds} s"
  # detect_leaks=0: PCL keeps static state for the life of the process.
  if ! ASAN_OPTIONS=detect_leaks=0 "build-fuzz/tests/fuzz/${t}_fuzz" "$work" -max_total_time="$seconds" \
      -rss_limit_mb=2048 -max_len=65536 -artifact_prefix="$findings/" -print_final_stats=1 2>&1 | tail -n 15; then
    status=1
  fi
done
exit "$status"
