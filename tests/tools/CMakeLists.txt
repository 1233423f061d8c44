# `fleetmap --version` as a user runs it: the project version and the commit.
fleetmap_add_test(tools_version_cli_test SOURCES version_cli_test.cpp LIBS fleetmap::sim)
target_compile_definitions(tools_version_cli_test PRIVATE
  FLEETMAP_PROJECT_VERSION="${PROJECT_VERSION}"
  FLEETMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(tools_version_cli_test fleetmap)

# Outside a git checkout (a source tarball) the commit is "unknown": the
# script form of cmake/GitCommit.cmake on an empty directory that git may not
# search above.
set(not_a_checkout "${CMAKE_CURRENT_BINARY_DIR}/not_a_checkout")
file(MAKE_DIRECTORY "${not_a_checkout}")
add_test(NAME GitCommit.UnknownOutsideAGitCheckout
  COMMAND ${CMAKE_COMMAND} -DFLEETMAP_GIT_DIR=${not_a_checkout} -P ${PROJECT_SOURCE_DIR}/cmake/GitCommit.cmake)
set_tests_properties(GitCommit.UnknownOutsideAGitCheckout PROPERTIES
  PASS_REGULAR_EXPRESSION "^unknown[\r\n]*$"
  ENVIRONMENT "GIT_CEILING_DIRECTORIES=${CMAKE_CURRENT_BINARY_DIR}")

# The SDK end to end: cmake --install into a scratch prefix, then
# examples/robot_integration built against it and run (docs/sdk.md).
fleetmap_add_test(tools_sdk_example_test SOURCES sdk_example_test.cpp LIBS fleetmap::sim fleetmap::dataset)
target_compile_definitions(tools_sdk_example_test PRIVATE
  FLEETMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FLEETMAP_CMAKE_COMMAND="${CMAKE_COMMAND}"
  FLEETMAP_CMAKE_GENERATOR="${CMAKE_GENERATOR}"
  FLEETMAP_MAKE_PROGRAM="${CMAKE_MAKE_PROGRAM}"
  FLEETMAP_CXX_COMPILER="${CMAKE_CXX_COMPILER}"
  FLEETMAP_CXX_LAUNCHER="${CMAKE_CXX_COMPILER_LAUNCHER}")
add_dependencies(tools_sdk_example_test fleetmap)

# Autoware's divided point-cloud map: layout, round trip, bad input (docs/autoware.md).
fleetmap_add_test(tools_autoware_map_test SOURCES autoware_map_test.cpp LIBS fleetmap::autoware yaml-cpp)
add_dependencies(tools_autoware_map_test fleetmap)

# The Debian package (cmake/Packaging.cmake): cpack, then its files, its
# Depends, the systemd unit and the packaged binary's --version.
add_test(NAME Packaging.DebianPackage
  COMMAND bash ${PROJECT_SOURCE_DIR}/tools/package_deb.sh ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/deb_package)
set_tests_properties(Packaging.DebianPackage PROPERTIES TIMEOUT 300)
# `fleetmap migrate` stopped half way and resumed (SQLite to SQLite).
fleetmap_add_test(tools_migrate_cli_test SOURCES migrate_cli_test.cpp
  LIBS fleetmap::sim fleetmap::storage nlohmann_json::nlohmann_json)
add_dependencies(tools_migrate_cli_test fleetmap)

# CPU and memory of a process tree: children found, reaped children's CPU kept.
fleetmap_add_test(tools_process_tree_sample_test SOURCES process_tree_sample_test.cpp LIBS fleetmap::process_sample)

# A few-second `fleetmap loadtest` against a real `fleetmap serve` (SQLite),
# asserting the invariants it reads back from the server.
add_test(NAME tools_loadtest_smoke
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/loadtest_smoke.sh $<TARGET_FILE:fleetmap> ${PROJECT_SOURCE_DIR})
set_tests_properties(tools_loadtest_smoke PROPERTIES TIMEOUT 120)

# tools/cluster.sh end to end (PostgreSQL primary + hot standby, two servers,
# nginx): a short loadtest through nginx with one server killed, the blob
# cache, replication. Skips (77) only when nginx or PostgreSQL is absent.
add_test(NAME tools_cluster_smoke
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cluster_smoke.sh $<TARGET_FILE:fleetmap> ${PROJECT_SOURCE_DIR})
set_tests_properties(tools_cluster_smoke PROPERTIES TIMEOUT 180 SKIP_RETURN_CODE 77 LABELS postgres)

# A sensor stream read ahead on a worker: the same messages, end and error.
fleetmap_add_test(tools_prefetched_stream_test SOURCES prefetched_stream_test.cpp LIBS fleetmap::prefetched_stream)

# The progress line of long commands: drawn on a terminal, quiet when piped.
fleetmap_add_test(tools_progress_reporter_test SOURCES progress_reporter_test.cpp LIBS fleetmap::cli_progress)
fleetmap_add_test(tools_progress_cli_test SOURCES progress_cli_test.cpp)
add_dependencies(tools_progress_cli_test fleetmap)
