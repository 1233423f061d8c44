fleetmap_add_test(repair_ring_model_test SOURCES ring_model_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(repair_kd_tree_test SOURCES kd_tree_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_features_test SOURCES loam_features_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_deskew_test SOURCES loam_deskew_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_odometry_test SOURCES loam_odometry_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_kitti_test SOURCES loam_kitti_test.cpp LIBS fleetmap::repair)
fleetmap_add_test(loam_allocation_test SOURCES loam_allocation_test.cpp LIBS fleetmap::repair)

# Not a test: prints ms per sweep (see the file's header for usage).
if(FLEETMAP_BUILD_BENCHMARKS)
  add_executable(loam_bench loam_bench.cpp)
  fleetmap_target_options(loam_bench)
  target_link_libraries(loam_bench PRIVATE fleetmap::repair)
endif()
