fleetmap_add_library(mapserver
  map_frame.cpp
  tile_grid.cpp
)
target_link_libraries(fleetmap_mapserver
  PUBLIC fleetmap::storage Eigen3::Eigen
  PRIVATE ${GeographicLib_LIBRARIES})
target_include_directories(fleetmap_mapserver SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})
