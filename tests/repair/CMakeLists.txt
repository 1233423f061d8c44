fleetmap_add_test(repair_ring_model_test SOURCES ring_model_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_kd_tree_test SOURCES kd_tree_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_features_test SOURCES loam_features_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_deskew_test SOURCES loam_deskew_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_odometry_test SOURCES loam_odometry_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_registration_test SOURCES loam_registration_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_gravity_alignment_test SOURCES loam_gravity_alignment_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_motion_prior_test SOURCES loam_motion_prior_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_kitti_test SOURCES loam_kitti_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_allocation_test SOURCES loam_allocation_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_localizer_test SOURCES loam_localizer_test.cpp LIBS fleetmap::repair)
# Runs the fleetmap binary (localize --method loam, eval) on a short simulated run.
fleetmap_add_test(loam_localize_cli_test SOURCES loam_localize_cli_test.cpp
  LIBS fleetmap::sim nlohmann_json::nlohmann_json)
add_dependencies(loam_localize_cli_test fleetmap)
# Runs the fleetmap binary (eval-tiles --baseline) on a short simulated run.
fleetmap_add_test(repair_eval_tiles_cli_test SOURCES eval_tiles_cli_test.cpp
  LIBS fleetmap::sim nlohmann_json::nlohmann_json)
add_dependencies(repair_eval_tiles_cli_test fleetmap)

# Not a test: prints ms per sweep (see the file's header for usage).
if(FLEETMAP_BUILD_BENCHMARKS)
  add_executable(loam_bench loam_bench.cpp)
  fleetmap_target_options(loam_bench)
  target_link_libraries(loam_bench PRIVATE fleetmap::repair)
endif()

# The repair engine (pose graph, occupancy fusion, validation, gate, commit).
fleetmap_add_test(repair_pose_graph_test SOURCES pose_graph_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_occupancy_fusion_test SOURCES occupancy_fusion_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_vertical_gap_fill_test SOURCES vertical_gap_fill_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_gate_test SOURCES repair_gate_test.cpp LIBS fleetmap::repair fleetmap::storage)
fleetmap_add_test(repair_head_confirmation_test SOURCES head_confirmation_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_loam_settings_from_lidar_test SOURCES loam_settings_from_lidar_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_accuracy_test SOURCES repair_accuracy_test.cpp LIBS fleetmap::repair)
