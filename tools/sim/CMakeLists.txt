# The dataset simulator: world, ray casting, lidar, survey and scenarios (C1),
# trajectory and IMU/GNSS/wheel models (C2). One library, fleetmap::sim.
fleetmap_add_library(sim
  world.cpp
  world_generation.cpp
  urban_blocks.cpp
  styled_blocks.cpp
  raycaster.cpp
  actors.cpp
  lidar_model.cpp
  survey.cpp
  scenario.cpp
  trajectory.cpp
  imu_model.cpp
  gnss_model.cpp
  wheel_model.cpp
  dataset_simulation.cpp
  city_map.cpp
)
target_link_libraries(fleetmap_sim
  PUBLIC fleetmap::storage fleetmap::mapserver fleetmap::dataset Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE TBB::tbb)
