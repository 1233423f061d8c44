# ROS bags (MCAP, rosbag2 SQLite) and their CDR messages, read into and
# written from fleetmap datasets (docs/dataset-format.md).
fleetmap_add_library(rosbag
  cdr.cpp
  ros_messages.cpp
  lz4_frame.cpp
  mcap_reader.cpp
  mcap_writer.cpp
  rosbag2_sqlite.cpp
  bag_source.cpp
  point_cloud_fields.cpp
  rosbag_import.cpp
  rosbag_import_plan.cpp
  rosbag_export.cpp
)
target_link_libraries(fleetmap_rosbag
  PUBLIC fleetmap::dataset Eigen3::Eigen
  PRIVATE SQLite::SQLite3 PkgConfig::ZSTD PkgConfig::LZ4 ZLIB::ZLIB)

# ROS 1 bags through Debian's librosbag-storage-dev (optional: without it
# .bag files are refused as unimplemented). Its headers include ROS 2's
# pluginlib, class_loader, rcpputils and ament_index_cpp from their own folders.
find_path(ROSBAG_STORAGE_INCLUDE_DIR rosbag/bag.h)
find_library(ROSBAG_STORAGE_LIBRARY rosbag_storage)
target_sources(fleetmap_rosbag PRIVATE ros1_bag.cpp ros1_bag_records.cpp)
find_package(BZip2 REQUIRED)  # ROS 1 bz2 chunks, opened to find a damaged one
target_link_libraries(fleetmap_rosbag PRIVATE BZip2::BZip2)
if(ROSBAG_STORAGE_INCLUDE_DIR AND ROSBAG_STORAGE_LIBRARY)
  set(FLEETMAP_HAVE_ROS1 ON CACHE INTERNAL "")
  add_library(fleetmap_deps_ros1 INTERFACE)
  target_include_directories(fleetmap_deps_ros1 SYSTEM INTERFACE ${ROSBAG_STORAGE_INCLUDE_DIR}
    /usr/include/pluginlib /usr/include/class_loader /usr/include/rcpputils /usr/include/rcutils
    /usr/include/ament_index_cpp)
  target_link_libraries(fleetmap_deps_ros1 INTERFACE ${ROSBAG_STORAGE_LIBRARY} roscpp_serialization rostime
    cpp_common console_bridge boost_filesystem)
  target_compile_definitions(fleetmap_deps_ros1 INTERFACE FLEETMAP_HAVE_ROS1)
  target_link_libraries(fleetmap_rosbag PRIVATE fleetmap_deps_ros1)
else()
  set(FLEETMAP_HAVE_ROS1 OFF CACHE INTERNAL "")
  message(STATUS "librosbag-storage-dev not found: ROS 1 bags are not supported")
endif()
