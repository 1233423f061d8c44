find_package(GTest REQUIRED)
include(GoogleTest)

# Small real recordings ship with the repository (tests/data, provenance and
# licences in tests/data/README.md); tests that use them skip with a message
# when a file is absent.
set(FLEETMAP_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/tests/data")

# fleetmap_add_test(<name> SOURCES ... LIBS ...)
function(fleetmap_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  fleetmap_target_options(${name})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    FLEETMAP_SHARED_DATA_DIR="${FLEETMAP_SHARED_DATA_DIR}"
    FLEETMAP_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

add_subdirectory(storage)
add_subdirectory(mapserver)
add_subdirectory(localizer)
add_subdirectory(repair)
add_subdirectory(api)
add_subdirectory(sim)
add_subdirectory(dataset)
add_subdirectory(rosbag)
add_subdirectory(sensors)
add_subdirectory(web)
add_subdirectory(tools)
add_subdirectory(config)
add_subdirectory(robot)
add_subdirectory(fuzz)
