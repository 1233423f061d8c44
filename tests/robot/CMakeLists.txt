# `fleetmap robot` on loopback with `fleetmap serve` and `fleetmap play` (docs/robot.md).
fleetmap_add_test(robot_cli_test SOURCES robot_cli_test.cpp
  LIBS fleetmap::sim fleetmap::dataset fleetmap::localizer fleetmap::sensors PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
add_dependencies(robot_cli_test fleetmap)
# The robot runtime's pieces: clock policy, input queue, NMEA fixes.
fleetmap_add_test(robot_runtime_test SOURCES robot_runtime_test.cpp LIBS fleetmap::robot_runtime)
