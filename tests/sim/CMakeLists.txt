fleetmap_add_test(sim_tests
  SOURCES
    world_test.cpp
    world_styles_test.cpp
    raycaster_test.cpp
    lidar_model_test.cpp
    survey_scenario_test.cpp
    scenario_placement_test.cpp
  LIBS fleetmap::sim nlohmann_json::nlohmann_json)

# Trajectory, IMU, GNSS and wheel models, and the whole pipeline's determinism (C2).
fleetmap_add_test(sim_sensor_tests
  SOURCES sensor_models_test.cpp simulation_determinism_test.cpp
  LIBS fleetmap::sim fleetmap::dataset fleetmap::mapserver)

# The city-scale map generator on tiny cities (issue 22; the full size is in docs/scale.md).
fleetmap_add_test(sim_city_tests
  SOURCES city_map_test.cpp
  LIBS fleetmap::sim fleetmap::storage)
