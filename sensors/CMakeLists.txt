# Sensor decoders: plain functions from sensor bytes to the localizer's
# sensor messages (localizer/sensor_data.hpp), shared by the dataset importers
# and the robot's live mode. No I/O, no threads, no sockets.
fleetmap_add_library(sensors
  velodyne_model.cpp
  velodyne_packet.cpp
  velodyne_sweep_decoder.cpp
  velodyne_sweep_encoder.cpp
  nmea.cpp
  sensor_datagram.cpp
)
target_link_libraries(fleetmap_sensors PUBLIC fleetmap::storage Eigen3::Eigen)
