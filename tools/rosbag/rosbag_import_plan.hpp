// How `fleetmap rosbag import` reads a bag: a first pass over it surveys the
// topics, the lidar's ring model, the frames and the time zero, and decides
// the plan that the conversion pass (rosbag_import.cpp) then follows.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "tools/dataset/dataset_metadata.hpp"
#include "tools/rosbag/bag_source.hpp"
#include "tools/rosbag/ros_messages.hpp"
#include "tools/rosbag/rosbag_import.hpp"

namespace fleetmap::rosbag::bag_import {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadToDeg = 180.0 / kPi;

// The message types the import reads.
inline constexpr const char* kPointCloud2 = "sensor_msgs/PointCloud2";
inline constexpr const char* kImu = "sensor_msgs/Imu";
inline constexpr const char* kNavSatFix = "sensor_msgs/NavSatFix";
inline constexpr const char* kOdometry = "nav_msgs/Odometry";
inline constexpr const char* kTwistStamped = "geometry_msgs/TwistStamped";
inline constexpr const char* kQuaternionStamped = "geometry_msgs/QuaternionStamped";
inline constexpr const char* kTfMessage = "tf2_msgs/TFMessage";

// How a topic's messages are serialised.
WireFormat wire_format(const BagTopic& t);

// Everything the survey decided: topics, the ring model, the time zero.
struct Plan {
  BagInspection inspection;
  dataset::DatasetMetadata metadata;
  std::map<int, int> ring_index;   // the driver's ring number -> fleetmap ring (ascending elevation)
  bool ring_by_elevation = false;  // no ring field: nearest of options.ring_elevations_deg
  bool time_from_azimuth = false;
  std::int64_t zero_ns = 0;
};

// The survey pass over `bag` and what it decided.
Result<Plan> make_plan(const std::string& bag, const RosbagImportOptions& options);

}  // namespace fleetmap::rosbag::bag_import
