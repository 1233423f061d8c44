// A ROS 1 bag (format 2.0, http://wiki.ros.org/Bags/Format/2.0) walked
// record by record, without librosbag-storage: the library reports a damaged
// bag without saying where, so the importer checks the records itself and
// names the byte offset, as the MCAP reader does.
//
// The format: the line "#ROSBAG V2.0\n", then records of
//   u32 header_len, header (fields: u32 len, "name=value"), u32 data_len, data
// with the field "op" naming the record: 0x03 bag header (index_pos,
// conn_count, chunk_count), 0x05 chunk (compression none/bz2/lz4, size =
// uncompressed bytes; its data holds message data 0x02 and connection 0x07
// records), 0x04 index data, 0x06 chunk info, 0x07 connection.
#pragma once

#include <cstdint>
#include <string>

#include "storage/status.hpp"

namespace fleetmap::rosbag {

struct Ros1BagCheckOptions {
  // Also decompress every chunk and walk the records inside (reads the whole
  // bag); otherwise only record headers are read and chunk data is skipped.
  bool open_chunks = false;
  std::uint64_t max_chunk_bytes = 512ull << 20;  // uncompressed, the MCAP reader's record limit
  std::uint32_t max_header_bytes = 1u << 20;     // a record header holds a few short fields
};

struct Ros1BagCheck {
  std::uint64_t records = 0, chunks = 0, chunk_records = 0;
};

// kInvalidArgument: not a ROS 1 bag, or another format version. kDataLoss
// "BAG at byte N: ..." for a record cut by the end of the file, a header
// field overrunning its header, a missing or unknown op, an unknown
// compression, a chunk that fails to decompress or whose records overrun it,
// a bag header without an index or with one beyond the end.
// kResourceExhausted for a chunk or record header over the limits.
Result<Ros1BagCheck> check_ros1_bag(const std::string& path, const Ros1BagCheckOptions& options = {});

}  // namespace fleetmap::rosbag
