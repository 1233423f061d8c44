fleetmap_add_test(dataset_tests
  SOURCES scan_codec_test.cpp dataset_roundtrip_test.cpp dataset_errors_test.cpp kitti_reader_test.cpp
    kitti_recording_test.cpp
  LIBS fleetmap::dataset)
target_link_libraries(dataset_tests PRIVATE nlohmann_json::nlohmann_json)
