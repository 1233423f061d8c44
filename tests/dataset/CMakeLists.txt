fleetmap_add_test(dataset_tests
  SOURCES scan_codec_test.cpp dataset_roundtrip_test.cpp dataset_errors_test.cpp kitti_reader_test.cpp
    kitti_recording_test.cpp
  LIBS fleetmap::dataset)
target_link_libraries(dataset_tests PRIVATE nlohmann_json::nlohmann_json)

# The fleetmap binary on bad sensor files and careless options (issue 17).
fleetmap_add_test(dataset_input_limits_cli_tests SOURCES input_limits_cli_test.cpp
  LIBS fleetmap::dataset nlohmann_json::nlohmann_json)
add_dependencies(dataset_input_limits_cli_tests fleetmap)
