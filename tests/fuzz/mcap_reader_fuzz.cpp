// Fuzz target: the MCAP reader (records, chunks, zstd/lz4 decompression,
// CRCs) on arbitrary bytes, and every message it yields through the CDR and
// ROS 1 decoders of the importer's message types and the PointCloud2 field reader.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "tools/rosbag/mcap_reader.hpp"
#include "tools/rosbag/point_cloud_fields.hpp"
#include "tools/rosbag/ros_messages.hpp"

namespace {

using namespace fleetmap;
using namespace fleetmap::rosbag;

void decode_all(std::string_view data, WireFormat f) {
  (void)decode_header(data, f);
  (void)decode_imu(data, f);
  (void)decode_nav_sat_fix(data, f);
  (void)decode_odometry(data, f);
  (void)decode_twist_stamped(data, f);
  (void)decode_quaternion_stamped(data, f);
  (void)decode_tf_message(data, f);
  auto cloud = decode_point_cloud2(data, f);
  if (!cloud.ok()) return;
  auto layout = cloud_layout(*cloud);
  if (!layout.ok()) return;
  std::size_t n = 0;
  for_each_point(*cloud, *layout, [&](const CloudPoint&) { ++n; });
  if (n != static_cast<std::size_t>(cloud->width) * cloud->height) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  McapVisitor v;
  v.on_message = [](const McapMessage& m) {
    // Both wire formats: an MCAP may hold ROS 1 messages too.
    decode_all(m.data, WireFormat::kCdr);
    decode_all(m.data, WireFormat::kRos1);
    return Status::Ok();
  };
  McapLimits limits;
  limits.max_record_bytes = 1 << 20;
  limits.max_chunk_bytes = 4 << 20;
  (void)read_mcap_bytes(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.mcap", v, limits);
  return 0;
}
