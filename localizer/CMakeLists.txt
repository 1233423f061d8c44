fleetmap_add_library(localizer
  deskew.cpp
  divergence_detector.cpp
  free_space_checker.cpp
  gnss_multipath_guard.cpp
  gnss_measurement.cpp
  localizer_pipeline.cpp
  imu_sample_gate.cpp
  map_target_manager.cpp
  ndt_matcher.cpp
  ndt_target.cpp
  ndt_voxel_map.cpp
  relocalizer.cpp
  se3.cpp
  tile_mismatch_monitor.cpp
  trajectory_evaluation.cpp
  trajectory_io.cpp
  ukf.cpp
  ukf_measurements.cpp
  voxel_downsample.cpp
  voxel_stats.cpp
)
target_link_libraries(fleetmap_localizer
  PUBLIC fleetmap::mapserver Eigen3::Eigen TBB::tbb
  PRIVATE fleetmap_deps::octomap nlohmann_json::nlohmann_json)
