# ROS bags: CDR messages, the MCAP reader/writer, import and export round trips.
fleetmap_add_test(rosbag_format_tests SOURCES cdr_messages_test.cpp mcap_test.cpp cloud_layouts_test.cpp LIBS fleetmap::rosbag)
fleetmap_add_test(rosbag_roundtrip_tests SOURCES rosbag_roundtrip_test.cpp gnss_lever_arm_test.cpp
  LIBS fleetmap::rosbag fleetmap::sim fleetmap::localizer)
add_dependencies(rosbag_roundtrip_tests fleetmap)
if(FLEETMAP_HAVE_ROS1)
  # The ROS 1 round trip writes its bags with rosbag_storage and the ROS 1 message classes.
  target_link_libraries(rosbag_roundtrip_tests PRIVATE fleetmap_deps_ros1)
endif()
if(FLEETMAP_HAVE_ROS1)
  # The ROS 1 record walk against bags rosbag_storage writes, and damaged copies.
  fleetmap_add_test(rosbag_ros1_tests SOURCES ros1_bag_records_test.cpp LIBS fleetmap::rosbag)
  target_link_libraries(rosbag_ros1_tests PRIVATE fleetmap_deps_ros1)
endif()
