fleetmap_add_library(mapserver
  map_frame.cpp
  tile_grid.cpp
  # Point-cloud import / export (issue 2).
  lzf.cpp
  pcd_format.cpp
  pcd_stream_reader.cpp
  pcd_writer.cpp
  ply_header.cpp
  tile_partitioner.cpp
  voxel_downsample.cpp
  map_importer.cpp
  map_exporter.cpp
  store_tile_source.cpp
  survey_level_landing.cpp
  survey_viewpoints.cpp
  # Validity: mismatch reports -> scores and repair flags (issue 6, docs/validity.md).
  validity_fusion.cpp
  validity_updater.cpp
  validity_confirmation.cpp
  validity_detection_scoring.cpp
)
target_link_libraries(fleetmap_mapserver
  PUBLIC fleetmap::storage Eigen3::Eigen
  PRIVATE ${GeographicLib_LIBRARIES})
target_include_directories(fleetmap_mapserver SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})
target_link_libraries(fleetmap_mapserver PRIVATE TBB::tbb)
target_link_libraries(fleetmap_mapserver PRIVATE nlohmann_json::nlohmann_json)  # validity evidence_json

# PLY through PCL, in its own small library so that only the targets that read
# PLY (tools, its test) include or link PCL; the rest of mapserver stays free of it.
fleetmap_add_library(mapserver_ply ply_reader.cpp)
target_link_libraries(fleetmap_mapserver_ply PUBLIC fleetmap::mapserver PRIVATE fleetmap_deps::pcl)
