// ROS bags (rosbag2 directories, .mcap, .db3, ROS 1 .bag) as fleetmap datasets
// (docs/dataset-format.md, "Bringing a robot's recording").
//
// Two streaming passes over the bag, so memory stays bounded whatever its
// length: the survey counts topics, finds the sensors by message type (or
// the topics given), reads /tf_static and learns the lidar's ring model from
// its first clouds; the conversion writes every message through
// DatasetWriter into OUT.partial, renamed onto OUT only when all went well.
// Only GNSS fixes are held (to pair each with the heading of the same
// instant): 5-20 Hz, bounded by kMaxGnssFixes.
//
// Message types: sensor_msgs/PointCloud2 (fields x y z, optional intensity,
// ring, per-point time as Velodyne `time` (float s since the stamp), Ouster
// `t` / Livox `offset_time` (uint32 ns) or Hesai `timestamp` (float64
// absolute s); without one, times come from the azimuth as for KITTI),
// sensor_msgs/Imu, sensor_msgs/NavSatFix, a heading (sensor_msgs/Imu or
// geometry_msgs/QuaternionStamped whose topic name says "heading": ENU yaw
// of its orientation), nav_msgs/Odometry or geometry_msgs/TwistStamped for
// wheel speed (twist.linear.x), tf2_msgs/TFMessage on /tf_static for the
// extrinsics.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"
#include "tools/dataset/dataset_metadata.hpp"

namespace fleetmap::rosbag {

struct RosbagImportOptions {
  // Empty: found by message type.
  std::string lidar_topic, imu_topic, gnss_topic, heading_topic, wheel_topic;
  std::string base_frame = "base_link";
  // Override /tf_static.
  std::optional<dataset::Extrinsic> lidar_to_base, imu_to_base;
  std::optional<Eigen::Vector3d> gnss_antenna_in_base_m;
  // The map frame's WGS84 origin; default: the first GNSS fix.
  std::optional<GeoOrigin> origin;
  // For clouds without a ring field: the beams' elevations (ascending, deg);
  // each point gets the nearest one.
  std::vector<double> ring_elevations_deg;
  // The sensors' noise parameters (metadata.json's `noise`; a bag has none):
  // the localizer's filter takes the IMU's from here.
  std::map<std::string, std::map<std::string, double>> noise;
  double min_range_m = 0.5;
  double max_range_m = 100.0;
  int ring_survey_clouds = 20;  // clouds read to learn the ring elevations
  bool overwrite = false;
};

struct BagTopicInfo {
  std::string name, type;
  std::uint64_t messages = 0;
  double first_s = 0.0, last_s = 0.0;  // header stamps (log time when there is no header), unix s
  double rate_hz = 0.0;
  std::string role;  // "lidar", "imu", "gnss", "heading", "wheel", "tf_static" or ""
};

struct BagInspection {
  std::string bag;
  std::vector<BagTopicInfo> topics;
  std::string lidar_topic, imu_topic, gnss_topic, heading_topic, wheel_topic;
  std::vector<std::string> cloud_fields;  // of the lidar topic's first cloud
  std::string point_time;                 // "time field NAME" or "from azimuth"
  std::vector<double> ring_elevations_deg;
  Eigen::Vector3d gnss_antenna_in_base_m = Eigen::Vector3d::Zero();  // the dataset's lever arm
  std::vector<std::string> tf_static;                                // "parent -> child"
  std::vector<std::string> warnings;
};

struct RosbagImportResult {
  BagInspection inspection;
  std::size_t scans = 0, points = 0, dropped_points = 0, imu = 0, gnss = 0, gnss_without_fix = 0, wheel = 0;
  std::size_t out_of_order = 0;  // messages dropped because their stamp went backwards
  double duration_s = 0.0;
};

// The survey alone (`fleetmap dataset inspect-bag`).
Result<BagInspection> inspect_bag(const std::string& bag, const RosbagImportOptions& options = {});

// Survey + conversion into `out_dir`. A bag with none of the needed topics is
// kInvalidArgument; read errors name the bag file and the byte offset (row
// for .db3). On any error nothing is left at out_dir.
Result<RosbagImportResult> import_rosbag(const std::string& bag, const std::string& out_dir,
                                         const RosbagImportOptions& options = {});

}  // namespace fleetmap::rosbag
