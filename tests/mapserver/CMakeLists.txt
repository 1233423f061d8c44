fleetmap_add_test(mapserver_tests
  SOURCES map_frame_test.cpp tile_grid_test.cpp
  LIBS fleetmap::mapserver)

# Point-cloud import / export (issue 2). PCL only in pcl_reference_test.cpp,
# the reference the readers are checked against.
fleetmap_add_test(mapserver_io_tests
  SOURCES pcd_stream_reader_test.cpp tile_partitioner_test.cpp map_import_export_test.cpp pcl_reference_test.cpp
          point_count_limits_test.cpp
  LIBS fleetmap::mapserver fleetmap::mapserver_ply fleetmap::storage fleetmap_deps::pcl)

# Validity fusion, the store updater and detection scoring (issue 6, docs/validity.md).
fleetmap_add_test(mapserver_validity_tests
  SOURCES validity_fusion_test.cpp validity_report_fusion_test.cpp validity_updater_test.cpp
          validity_detection_scoring_test.cpp
  LIBS fleetmap::mapserver fleetmap::storage nlohmann_json::nlohmann_json)
# ... and through a real HTTP server (report POST -> validity routes).
fleetmap_add_test(mapserver_validity_server_tests
  SOURCES validity_server_test.cpp
  LIBS fleetmap::api fleetmap::mapserver fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
       SQLite::SQLite3)
