# Fuzz targets: one LLVMFuzzerTestOneInput per reader (NAME_fuzz.cpp), seeds
# in corpus/NAME/. In the normal build each target is a corpus-replay
# executable (fuzz_replay_main.cpp) that ctest runs over its seeds; with
# -DFLEETMAP_FUZZ=ON (clang) libFuzzer supplies main and AddressSanitizer
# watches every read (tools/fuzz.sh builds that and runs each target).
function(fleetmap_add_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  if(FLEETMAP_FUZZ)
    add_executable(${name}_fuzz ${name}_fuzz.cpp)
    target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name}_fuzz ${name}_fuzz.cpp fuzz_replay_main.cpp)
    add_test(NAME fuzz_corpus_${name} COMMAND ${name}_fuzz ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(fuzz_corpus_${name} PROPERTIES TIMEOUT 60)
  endif()
  fleetmap_target_options(${name}_fuzz)
  target_link_libraries(${name}_fuzz PRIVATE ${ARG_LIBS})
endfunction()

fleetmap_add_fuzz_target(pcd_reader LIBS fleetmap::mapserver)
fleetmap_add_fuzz_target(ply_reader LIBS fleetmap::mapserver fleetmap::mapserver_ply)
fleetmap_add_fuzz_target(kitti_reader LIBS fleetmap::dataset)
fleetmap_add_fuzz_target(dataset_reader LIBS fleetmap::dataset)
