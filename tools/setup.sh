#!/usr/bin/env bash
# Installs every Debian 12 package fleetmap's build, demo and tests need, then
# configures and builds the project. Idempotent: re-running only rebuilds.
#
#   tools/setup.sh            install packages + build (Release) into build/
#   FLEETMAP_BUILD_DIR=dir    build somewhere else
#   FLEETMAP_SKIP_APT=1       skip the package step (already installed)
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}

packages=(
  build-essential cmake pkg-config ninja-build
  # Debian's PCL CMake config pulls VTK, which needs MPI's C package.
  libpcl-dev libopenmpi-dev
  libeigen3-dev libgeographiclib-dev liboctomap-dev
  libcpp-httplib-dev libssl-dev zlib1g-dev
  libsqlite3-dev sqlite3
  # The PostgreSQL tile store: libpq to build, a server for its tests (tools/pg_test_server.sh).
  libpq-dev postgresql
  nlohmann-json3-dev libcli11-dev libspdlog-dev libzstd-dev libtbb-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  # The fleetmap binary's allocator (cmake/Dependencies.cmake says why).
  libjemalloc-dev
  # Autoware's map YAML files (tools/autoware: export-autoware, import-autoware).
  libyaml-cpp-dev
  # Settings files (TOML) of localize, repair and serve (tools/config).
  libtomlplusplus-dev
  # ROS 1 bags (tools/rosbag/ros1_bag.cpp) and the ROS 1 message classes its tests write with.
  librosbag-storage-dev libsensor-msgs-dev libnav-msgs-dev libgeometry-msgs-dev libtf2-msgs-dev
  # ROS 1 bz2 chunks opened to find a damaged one (tools/rosbag/ros1_bag_records.cpp).
  libbz2-dev
  # Velodyne packet captures (fleetmap dataset import-pcap).
  libpcap-dev
  # tools/bench/http_bench.sh: the static-file baseline and the load generator.
  nginx-light wrk curl
  # The dashboard's browser test (tests/web) drives Debian's Chromium.
  chromium
  # Report pictures (tools/plot_report.py, tools/table1.py) with the system python3.
  python3-matplotlib
  # Fuzzing (tools/fuzz.sh): clang with libFuzzer and AddressSanitizer's runtimes.
  clang libclang-rt-14-dev
)
# The dashboard (web/) is bundled with Node.js >= 18 and npm at build time;
# Debian's nodejs 18 is enough, a newer node already on the machine is kept.
command -v node >/dev/null || packages+=(nodejs)
command -v npm >/dev/null || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [[ -z "${FLEETMAP_SKIP_APT:-}" && ${#missing[@]} -gt 0 ]]; then
  sudo_cmd=()
  [[ $(id -u) -ne 0 ]] && sudo_cmd=(sudo)
  echo "setup: installing ${#missing[@]} Debian packages: ${missing[*]}"
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
if [[ ! -f "$build_dir/CMakeCache.txt" ]]; then
  cmake -S "$repo_root" -B "$build_dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release
fi
cmake --build "$build_dir" --parallel "$(nproc)"
echo "setup: built into $build_dir"
