// A fleetmap dataset written as a ROS 2 bag: an MCAP file (chunked, zstd,
// lz4 or none) or a rosbag2 SQLite file (.db3), with the topics a robot's
// drivers would publish: /lidar/points (PointCloud2 in the Velodyne layout
// x y z intensity ring time), /imu/data (Imu), /gnss/fix (NavSatFix),
// /gnss/heading (Imu orientation = ENU yaw, when the fix has one),
// /wheel/odometry (Odometry, twist.linear.x), /tf_static (base_link to
// lidar_link and imu_link). Used by the round-trip tests and to show the
// importer on a known recording.
#pragma once

#include <string>

#include "storage/status.hpp"
#include "tools/rosbag/mcap_writer.hpp"

namespace fleetmap::rosbag {

struct RosbagExportOptions {
  McapWriterOptions mcap;  // for .mcap output
};

struct RosbagExportResult {
  std::size_t messages = 0, scans = 0;
};

// The format follows the extension of `out_path`: .mcap or .db3.
Result<RosbagExportResult> export_dataset_to_bag(const std::string& dataset_dir, const std::string& out_path,
                                                 const RosbagExportOptions& options = {});

}  // namespace fleetmap::rosbag
