# ROS bags (MCAP, rosbag2 SQLite) and their CDR messages, read into and
# written from fleetmap datasets (docs/dataset-format.md).
fleetmap_add_library(rosbag
  cdr.cpp
  ros_messages.cpp
  mcap_reader.cpp
  mcap_writer.cpp
  rosbag2_sqlite.cpp
  bag_source.cpp
  point_cloud_fields.cpp
  rosbag_import.cpp
  rosbag_export.cpp
)
target_link_libraries(fleetmap_rosbag
  PUBLIC fleetmap::dataset Eigen3::Eigen
  PRIVATE SQLite::SQLite3 PkgConfig::ZSTD PkgConfig::LZ4 ZLIB::ZLIB)
