// ROS 1 bags (format 2.0) read through Debian's librosbag-storage-dev: the
// library walks the bag's index and chunks (bz2, lz4); each message's bytes
// (ROS 1 serialization) reach the callbacks with encoding "ros1". Built only
// when the library is found (FLEETMAP_HAVE_ROS1); otherwise the call is
// kUnimplemented.
#pragma once

#include <string>

#include "storage/status.hpp"
#include "tools/rosbag/bag_source.hpp"

namespace fleetmap::rosbag {

bool ros1_bags_supported();

// kNotFound for a missing file; kDataLoss for a bag the library cannot read
// (truncated, unindexed, a chunk that fails to decompress), with the
// library's reason.
Status read_ros1_bag(const std::string& path, const BagCallbacks& callbacks);

}  // namespace fleetmap::rosbag
