# Every third-party dependency is found here, once, and exposed as an imported
# target. Headers of third-party libraries are SYSTEM so their warnings stay out.
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
# Debian ships GeographicLib's find module outside CMake's default path.
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED MODULE)
find_package(SQLite3 REQUIRED)
# libpq (libpq-dev) for the PostgreSQL tile store: PostgreSQL::PostgreSQL.
find_package(PostgreSQL REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(octomap REQUIRED)
# yaml-cpp (libyaml-cpp-dev): Autoware's map metadata (tools/autoware).
find_package(yaml-cpp REQUIRED)
# Settings files of the fleetmap CLI (tools/config); not an SDK dependency.
find_package(tomlplusplus 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
# lz4 frames: MCAP chunks (tools/rosbag).
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)

# Debian 12 builds cpp-httplib as a shared library described by pkg-config.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# jemalloc for the fleetmap binary: with one thread per connection (cpp-httplib)
# glibc's malloc arenas cost the server about 6 % of its requests/s under wrk
# (tools/bench/http_bench.sh); jemalloc's per-thread caches avoid that.
pkg_check_modules(JEMALLOC REQUIRED IMPORTED_TARGET jemalloc)

# Velodyne packet captures (tools/dataset/pcap_udp.hpp).
pkg_check_modules(PCAP REQUIRED IMPORTED_TARGET libpcap)

# PCL is heavy to configure and to compile against: only the targets that
# really need it (PCD/PLY I/O adapters, the PCL baseline in benchmarks) link it.
find_package(PCL 1.12 REQUIRED COMPONENTS common io registration filters kdtree)

if(NOT TARGET fleetmap_deps::octomap)
  add_library(fleetmap_deps::octomap INTERFACE IMPORTED)
  target_include_directories(fleetmap_deps::octomap SYSTEM INTERFACE ${OCTOMAP_INCLUDE_DIRS})
  target_link_libraries(fleetmap_deps::octomap INTERFACE ${OCTOMAP_LIBRARIES})
endif()

if(NOT TARGET fleetmap_deps::pcl)
  add_library(fleetmap_deps::pcl INTERFACE IMPORTED)
  target_include_directories(fleetmap_deps::pcl SYSTEM INTERFACE ${PCL_INCLUDE_DIRS})
  target_link_libraries(fleetmap_deps::pcl INTERFACE ${PCL_LIBRARIES})
  target_compile_definitions(fleetmap_deps::pcl INTERFACE ${PCL_DEFINITIONS})
endif()
