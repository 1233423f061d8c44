// Reading the points of a sensor_msgs/PointCloud2 whatever the driver's
// field layout: x, y, z (float32/64), optional intensity, ring and a
// per-point time, with every offset checked against point_step and every
// row against the data before a point is read.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "storage/status.hpp"
#include "tools/rosbag/ros_messages.hpp"

namespace fleetmap::rosbag {

enum class PointTimeKind {
  kNone,
  kRelativeSeconds,  // Velodyne `time` (float32 s since the stamp; may be negative)
  kRelativeNs,       // Ouster `t`, Livox `offset_time` (uint32 ns since the stamp)
  kAbsoluteSeconds,  // Hesai `timestamp` (float64 unix s)
};

struct FieldRef {
  std::uint32_t offset = 0;
  std::uint8_t datatype = 0;  // 0: absent
  bool present() const { return datatype != 0; }
};

struct CloudLayout {
  FieldRef x, y, z, intensity, ring, time;
  PointTimeKind time_kind = PointTimeKind::kNone;
  std::string time_field;
};

struct CloudPoint {
  double x = 0, y = 0, z = 0, intensity = 0;
  int ring = -1;        // -1 without a ring field
  double time_s = 0.0;  // since the header stamp (0 without a time field)
};

// kInvalidArgument for a cloud without x/y/z, big-endian data, an unknown
// datatype, fields beyond point_step or data shorter than its rows.
Result<CloudLayout> cloud_layout(const PointCloud2& cloud);

// Calls `fn` for each point in row order.
void for_each_point(const PointCloud2& cloud, const CloudLayout& layout,
                    const std::function<void(const CloudPoint&)>& fn);

}  // namespace fleetmap::rosbag
