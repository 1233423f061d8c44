// Writes a rosbag2 SQLite storage file (.db3) with rosbag2's schema
// (topics and messages tables, timestamp index), for tests and the exporter.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "storage/status.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace fleetmap::rosbag {

class Rosbag2SqliteWriter {
 public:
  static Result<Rosbag2SqliteWriter> open(const std::string& path);
  Rosbag2SqliteWriter(Rosbag2SqliteWriter&& other) noexcept;
  Rosbag2SqliteWriter& operator=(Rosbag2SqliteWriter&&) = delete;
  ~Rosbag2SqliteWriter();

  // `type` as ROS 2 spells it: "sensor_msgs/msg/Imu".
  Result<std::int64_t> add_topic(const std::string& name, const std::string& type);
  Status write(std::int64_t topic_id, std::int64_t stamp_ns, std::string_view cdr);
  Status close();  // commits

 private:
  Rosbag2SqliteWriter() = default;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* insert_ = nullptr;
  std::int64_t next_topic_ = 1;
  std::string path_;
};

}  // namespace fleetmap::rosbag
