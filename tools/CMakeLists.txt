# The fleetmap command: one binary, one file per subcommand (listed in
# commands.hpp / main.cpp). PCL reaches it only through fleetmap::mapserver_ply.
# The dataset format library (fleetmap::dataset: writer, reader, KITTI).
add_subdirectory(dataset)
# The dataset simulator library (fleetmap::sim).
add_subdirectory(sim)
# Autoware's divided point-cloud map, export and import (fleetmap::autoware).
add_subdirectory(autoware)
# ROS bags in and out (fleetmap::rosbag).
add_subdirectory(rosbag)
# Settings files (TOML, docs/configuration.md) and the localizer's settings
# for a recording: the CLI's own, not part of the SDK.
fleetmap_add_library(cli_settings
  config/settings_schema.cpp
  config/settings_schema_repair.cpp
  config/settings_schema_serve.cpp
  config/settings_schema_robot.cpp
  config/settings_file.cpp
  localize_settings.cpp
  robot/robot_settings.cpp
)
target_link_libraries(fleetmap_cli_settings
  PUBLIC fleetmap::localizer fleetmap::repair fleetmap::dataset fleetmap::mapserver
  PRIVATE tomlplusplus::tomlplusplus)
# The progress line of long commands (rate and ETA on a terminal, quiet when piped).
fleetmap_add_library(cli_progress progress_reporter.cpp)
# A sensor stream read ahead on a worker thread (replays decode beside localizing).
fleetmap_add_library(prefetched_stream prefetched_stream.cpp)
target_link_libraries(fleetmap_prefetched_stream PUBLIC fleetmap::dataset fleetmap::localizer)
# CPU and memory of a process tree from /proc (loadtest and benchmark reports).
fleetmap_add_library(process_sample process_tree_sample.cpp)
# The live runtime of `fleetmap robot` (fleetmap::robot_runtime).
add_subdirectory(robot)
add_executable(fleetmap
  main.cpp
  allocator_settings.cpp
  cli_args.cpp
  cmd_import.cpp
  cmd_export.cpp
  cmd_tiles.cpp
  cmd_align.cpp
  cmd_serve.cpp
  cmd_token.cpp
  cmd_sim.cpp
  cmd_dataset.cpp
  cmd_import_kitti.cpp
  cmd_rosbag.cpp
  cmd_dataset_pcap.cpp
  cmd_localize.cpp
  cmd_eval.cpp
  loam_replay.cpp
  partial_output_file.cpp
  cmd_eval_detection.cpp
  cmd_repair.cpp
  cmd_eval_tiles.cpp
  repair_inputs.cpp
  repair_settings.cpp
  cmd_repair_gaps.cpp
  cmd_export_autoware.cpp
  cmd_import_autoware.cpp
  cmd_play.cpp
  cmd_robot.cpp
  robot/robot_runtime.cpp
  cmd_bench.cpp
  cmd_migrate.cpp
  cmd_loadtest.cpp
  loadtest_checks.cpp
  cmd_city.cpp
  cmd_config.cpp
)
fleetmap_target_options(fleetmap)
# `fleetmap --version`: the project version and the commit (cmake/GitCommit.cmake).
fleetmap_git_commit(FLEETMAP_GIT_COMMIT ${PROJECT_SOURCE_DIR})
fleetmap_reconfigure_on_new_commit(${PROJECT_SOURCE_DIR})
configure_file(build_version.hpp.in ${PROJECT_BINARY_DIR}/generated/tools/build_version.hpp @ONLY)
target_include_directories(fleetmap PRIVATE ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(fleetmap PRIVATE
  fleetmap::mapserver
  fleetmap::mapserver_ply
  fleetmap::localizer
  fleetmap::repair
  fleetmap::storage
  fleetmap::api
  fleetmap::api_repair
  fleetmap::sim
  fleetmap::dataset
  fleetmap::autoware
  fleetmap::rosbag
  fleetmap::cli_settings
  fleetmap::cli_progress
  fleetmap::prefetched_stream
  fleetmap::process_sample
  fleetmap::robot_runtime
  CLI11::CLI11
  nlohmann_json::nlohmann_json
  PkgConfig::JEMALLOC)

if(FLEETMAP_BUILD_BENCHMARKS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
