fleetmap_add_test(localizer_ndt_tests
  SOURCES voxel_stats_test.cpp ndt_voxel_map_test.cpp ndt_matcher_test.cpp deskew_test.cpp fast_exp_test.cpp
  LIBS fleetmap::localizer)

fleetmap_add_test(localizer_filter_tests
  SOURCES ukf_test.cpp divergence_detector_test.cpp trajectory_evaluation_test.cpp map_target_manager_test.cpp
          relocalizer_test.cpp localizer_pipeline_test.cpp gnss_multipath_guard_test.cpp imu_sample_gate_test.cpp
          stationary_detector_test.cpp
  LIBS fleetmap::localizer)

fleetmap_add_test(localizer_window_tests SOURCES map_window_prefetch_test.cpp LIBS fleetmap::localizer)

fleetmap_add_test(localizer_drift_tests SOURCES trajectory_drift_test.cpp LIBS fleetmap::localizer)

fleetmap_add_test(localizer_mismatch_tests
  SOURCES free_space_checker_test.cpp tile_mismatch_monitor_test.cpp
  tile_mismatch_ray_count_test.cpp
  tile_mismatch_violated_places_test.cpp
  tile_mismatch_blur_test.cpp
  tile_mismatch_planted_hedge_test.cpp
  tile_mismatch_range_weight_test.cpp
  tile_mismatch_new_surface_test.cpp
  ray_selection_test.cpp
  free_space_survey_test.cpp
  free_space_prepared_tile_test.cpp
  seen_surfaces_test.cpp
  ring_trace_faces_test.cpp
  level_places_test.cpp
  survey_foliage_rays_test.cpp
  LIBS fleetmap::localizer fleetmap::mapserver nlohmann_json::nlohmann_json)

# The hits' checker voxels sorted once for map_support and check (HitVoxelKeys).
fleetmap_add_test(localizer_hit_keys_tests SOURCES hit_voxel_keys_test.cpp LIBS fleetmap::localizer fleetmap::mapserver)

# The mismatch monitor beside the next match: the same outputs as in order.
fleetmap_add_test(localizer_overlap_tests SOURCES mismatch_overlap_test.cpp LIBS fleetmap::localizer)

fleetmap_add_test(localizer_voxel_index_tests
  SOURCES voxel_column_index_test.cpp voxel_occupancy_grid_test.cpp voxel_ray_walk_test.cpp
          horizon_sectors_test.cpp free_space_horizon_test.cpp LIBS fleetmap::localizer fleetmap_deps::octomap)

fleetmap_add_test(localizer_alignment_tests SOURCES cloud_alignment_test.cpp LIBS fleetmap::localizer fleetmap::mapserver)

# The sub-tile window test of small damage (TileMismatchSettings::region_grid).
fleetmap_add_test(localizer_region_tests SOURCES tile_mismatch_region_test.cpp
  LIBS fleetmap::localizer fleetmap::mapserver nlohmann_json::nlohmann_json)
