# Fuzz targets: LLVMFuzzerTestOneInput in <name>_fuzz.cpp, seed corpus in
# corpus/<name>/. In the normal build each is linked with
# fuzz_replay_main.cpp and registered with ctest as fuzz_replay_<name>: every
# seed (and every crash saved into the corpus) is replayed once. With
# -DFLEETMAP_FUZZ=ON (clang; the top-level CMakeLists instruments every
# library) they are libFuzzer binaries, and ctest runs each for
# FLEETMAP_FUZZ_SECONDS on a copy of its corpus:
#   cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang -DFLEETMAP_FUZZ=ON
#   cmake --build build-fuzz --target json_body_fuzz && build-fuzz/tests/fuzz/json_body_fuzz CORPUS_DIR
set(FLEETMAP_FUZZ_SECONDS 60 CACHE STRING "Seconds ctest fuzzes each target for with FLEETMAP_FUZZ=ON")

function(fleetmap_add_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  set(target ${name}_fuzz)
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(FLEETMAP_FUZZ)
    add_executable(${target} ${name}_fuzz.cpp)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    # libFuzzer writes new inputs into its first corpus directory: a build-tree one, never the sources.
    set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus_${name})
    file(MAKE_DIRECTORY ${work})
    add_test(NAME fuzz_${name} COMMAND ${target} ${work} ${corpus} -max_total_time=${FLEETMAP_FUZZ_SECONDS}
                                       -rss_limit_mb=2048)
  else()
    add_executable(${target} ${name}_fuzz.cpp fuzz_replay_main.cpp)
    add_test(NAME fuzz_replay_${name} COMMAND ${target} ${corpus})
  endif()
  fleetmap_target_options(${target})
  target_link_libraries(${target} PRIVATE ${ARG_LIBS})
endfunction()

# api / codec (the server's untrusted inputs).
fleetmap_add_fuzz_target(json_body LIBS fleetmap::api nlohmann_json::nlohmann_json)
fleetmap_add_fuzz_target(tile_codec LIBS fleetmap::storage)
# File readers (import, align, localize's inputs).
fleetmap_add_fuzz_target(pcd_reader LIBS fleetmap::mapserver)
fleetmap_add_fuzz_target(ply_reader LIBS fleetmap::mapserver fleetmap::mapserver_ply)
fleetmap_add_fuzz_target(kitti_reader LIBS fleetmap::dataset)
fleetmap_add_fuzz_target(dataset_reader LIBS fleetmap::dataset)
fleetmap_add_fuzz_target(mcap_reader LIBS fleetmap::rosbag)
# Sensor decoders (the robot's live inputs and import-pcap's).
fleetmap_add_fuzz_target(velodyne_packet LIBS fleetmap::sensors)
fleetmap_add_fuzz_target(nmea LIBS fleetmap::sensors)
