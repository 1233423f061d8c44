fleetmap_add_test(mapserver_tests
  SOURCES map_frame_test.cpp tile_grid_test.cpp
  LIBS fleetmap::mapserver)
