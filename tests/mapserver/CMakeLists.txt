fleetmap_add_test(mapserver_tests
  SOURCES map_frame_test.cpp tile_grid_test.cpp
  LIBS fleetmap::mapserver)

# Point-cloud import / export (issue 2). PCL only in pcl_reference_test.cpp,
# the reference the readers are checked against.
fleetmap_add_test(mapserver_io_tests
  SOURCES pcd_stream_reader_test.cpp tile_partitioner_test.cpp map_import_export_test.cpp pcl_reference_test.cpp
  LIBS fleetmap::mapserver fleetmap::mapserver_ply fleetmap::storage fleetmap_deps::pcl)
