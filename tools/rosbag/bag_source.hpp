// One way to walk any recording the importer takes, message by message in
// file order: an MCAP file, a rosbag2 SQLite file (.db3), a ROS 1 bag
// (.bag, ros1_bag.hpp), or a rosbag2
// directory (metadata.yaml + its .mcap or .db3 files, in the order
// metadata.yaml lists them, else its .mcap, .db3 and .bag files sorted by
// name).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::rosbag {

struct BagTopic {
  std::string name;
  std::string type;      // normalized: "sensor_msgs/Imu"
  std::string encoding;  // "cdr"
};

struct BagMessage {
  const BagTopic* topic = nullptr;
  std::uint64_t log_time_ns = 0;
  std::string_view data;     // valid during the callback only
  std::string file;          // which file of the bag
  std::uint64_t offset = 0;  // where in it: byte offset (MCAP) or row id (.db3)
};

struct BagCallbacks {
  std::function<Status(const BagTopic&)> on_topic;
  std::function<Status(const BagMessage&)> on_message;
};

// The storage files of a bag path, checked to exist. kNotFound for a missing
// path, kInvalidArgument for a directory with no .mcap, .db3 or .bag file.
Result<std::vector<std::string>> bag_files(const std::string& path);

// Walks every file of the bag. A topic is reported once even when split
// files repeat it.
Status read_bag(const std::string& path, const BagCallbacks& callbacks);

// rosbag2's SQLite storage: tables topics(id, name, type,
// serialization_format, ...) and messages(id, topic_id, timestamp, data).
Status read_rosbag2_sqlite(const std::string& path, const BagCallbacks& callbacks);

}  // namespace fleetmap::rosbag
