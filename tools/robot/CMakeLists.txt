# The pieces of `fleetmap robot`'s live runtime (docs/robot.md): sockets,
# receivers, the clock policy, the bounded input queue and the outputs. The
# wiring itself (robot_runtime.cpp) is in the fleetmap binary, beside the
# localize settings it shares.
fleetmap_add_library(robot_runtime
  udp_socket.cpp
  sensor_clock.cpp
  input_queue.cpp
  nmea_fix_assembler.cpp
  lidar_receiver.cpp
  nmea_receiver.cpp
  sensor_datagram_receiver.cpp
  latency_recorder.cpp
  pose_board.cpp
  pose_http_server.cpp
  robot_metrics.cpp
)
target_link_libraries(fleetmap_robot_runtime
  PUBLIC fleetmap::sensors fleetmap::localizer fleetmap::api Threads::Threads
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
