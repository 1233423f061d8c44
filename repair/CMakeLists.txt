# repair: LOAM lidar odometry (ring model, features, de-skew, scan-to-scan
# and scan-to-map registration); the repair engine joins it later.
fleetmap_add_library(repair
  ring_model.cpp
  loam_features.cpp
  loam_deskew.cpp
  kd_tree.cpp
  feature_voxel_map.cpp
  loam_registration.cpp
  loam_gravity_alignment.cpp
  loam_motion_prior.cpp
  loam_odometry.cpp
  loam_localizer.cpp
  loam_settings_from_lidar.cpp
  pose_graph.cpp
  repair_scan_selection.cpp
  occupancy_fusion.cpp
  tile_rebuild.cpp
  tile_rebuild_settings.cpp
  vertical_gap_fill.cpp
  repair_validation.cpp
  repair_gate.cpp
  head_confirmation.cpp
  repair_commit.cpp
  cloud_accuracy.cpp
)
# localizer: the sensor messages (sensor_data.hpp) and voxel keys are its
# headers; the architecture's dependency order is repair -> localizer.
target_link_libraries(fleetmap_repair
  PUBLIC fleetmap::localizer fleetmap::mapserver Eigen3::Eigen TBB::tbb)
# The repair engine: OctoMap for free-space carving (occupancy_fusion.cpp),
# JSON for the evidence attached to repaired versions (repair_commit.cpp).
target_link_libraries(fleetmap_repair PRIVATE fleetmap_deps::octomap nlohmann_json::nlohmann_json)
