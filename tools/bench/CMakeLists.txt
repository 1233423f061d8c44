# Benchmarks: commands that print medians against a baseline measured in the
# same run (built when FLEETMAP_BUILD_BENCHMARKS is ON).
# The real recordings shipped with the repository (tests/data/README.md).
set(FLEETMAP_BENCH_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/tests/data")

# Tile codec vs PCD binary_compressed, commit throughput, read latency.
# The only storage target that sees PCL (for the PCD baseline).
add_executable(store_bench store_bench.cpp)
fleetmap_target_options(store_bench)
target_link_libraries(store_bench PRIVATE fleetmap::storage fleetmap_deps::pcl)
target_compile_definitions(store_bench PRIVATE FLEETMAP_SHARED_DATA_DIR="${FLEETMAP_BENCH_SHARED_DATA_DIR}")

# fleetmap's NDT vs PCL's NormalDistributionsTransform (localizer, issue 4).
add_executable(fleetmap_bench_ndt ndt_bench.cpp)
fleetmap_target_options(fleetmap_bench_ndt)
target_link_libraries(fleetmap_bench_ndt PRIVATE fleetmap::localizer fleetmap::mapserver fleetmap_deps::pcl TBB::tbb)
target_compile_definitions(fleetmap_bench_ndt PRIVATE FLEETMAP_SHARED_DATA_DIR="${FLEETMAP_BENCH_SHARED_DATA_DIR}")

# Simulator ray casting: grid vs brute force, lidar sweeps, survey time (issue 3).
add_executable(fleetmap_bench_sim sim_bench.cpp)
fleetmap_target_options(fleetmap_bench_sim)
target_link_libraries(fleetmap_bench_sim PRIVATE fleetmap::sim TBB::tbb)

# Map import throughput, peak RSS and tile read latency on a generated city
# (import_bench --points 20000000 for the issue's figure). PCL only as the
# whole-cloud-in-memory baseline.
add_executable(import_bench import_bench.cpp)
fleetmap_target_options(import_bench)
target_link_libraries(import_bench PRIVATE fleetmap::mapserver fleetmap::storage fleetmap_deps::pcl)

# The map, static files and wrk script behind tools/bench/http_bench.sh
# (fleetmap serve vs nginx on the same blobs).
add_executable(http_bench_fixture http_bench_fixture.cpp)
fleetmap_target_options(http_bench_fixture)
target_link_libraries(http_bench_fixture PRIVATE fleetmap::storage)

# Window queries, tile heads, blob reads and the change feed on several maps
# side by side (a district and a city, issue 22), through the store and HTTP.
add_executable(window_bench window_bench.cpp)
fleetmap_target_options(window_bench)
target_link_libraries(window_bench PRIVATE fleetmap::api fleetmap::storage PkgConfig::HTTPLIB)

# CPU and peak memory of process trees (a PostgreSQL server) while a command runs.
add_executable(process_watch process_watch.cpp)
fleetmap_target_options(process_watch)
target_link_libraries(process_watch PRIVATE fleetmap::process_sample)
