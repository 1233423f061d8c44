// A streaming reader of MCAP files (https://mcap.dev/spec, format version 0)
// written from the specification: it walks the file front to back, one
// record at a time, decompressing chunks (zstd, lz4 frame, or none) into a
// reused buffer, so memory stays bounded by the largest record or chunk
// whatever the file's size.
//
// Every record type of the spec is parsed and its lengths checked (Header,
// Footer, Schema, Channel, Message, Chunk, Message Index, Chunk Index,
// Attachment, Metadata, Data End, Attachment Index, Metadata Index,
// Statistics, Summary Offset); unknown opcodes (0x80-0xFF are private) are
// skipped, as the spec asks. Schemas, channels and messages reach the
// visitor; the rest is validated and skipped (the summary repeats what the
// data section already said).
//
// Errors name the source and the byte offset: kDataLoss for a truncated
// file, a chunk that fails to decompress or a CRC mismatch; kInvalidArgument
// for a malformed record; kResourceExhausted for a record or chunk larger
// than the limits; kUnimplemented for an unknown compression.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <string_view>

#include "storage/status.hpp"

namespace fleetmap::rosbag {

struct McapChannel {
  std::uint16_t id = 0;
  std::string topic;
  std::string message_encoding;  // "cdr" for ROS 2
  std::string schema_name;       // "sensor_msgs/msg/Imu"; empty without a schema
  std::string schema_encoding;   // "ros2msg", "ros2idl", ...
  std::map<std::string, std::string> metadata;
};

struct McapMessage {
  const McapChannel* channel = nullptr;
  std::uint32_t sequence = 0;
  std::uint64_t log_time_ns = 0;
  std::uint64_t publish_time_ns = 0;
  std::string_view data;          // valid during the callback only
  std::uint64_t file_offset = 0;  // of the Message record, or of its Chunk
};

struct McapLimits {
  // The largest record read into memory, and the largest chunk after
  // decompression (rosbag2 writes chunks of a few MiB; one point cloud of a
  // 128-beam lidar is ~13 MiB).
  std::uint64_t max_record_bytes = std::uint64_t{512} << 20;
  std::uint64_t max_chunk_bytes = std::uint64_t{512} << 20;
};

struct McapVisitor {
  std::function<Status(const McapChannel&)> on_channel;
  std::function<Status(const McapMessage&)> on_message;
  // Every record's opcode and file offset (records inside chunks included).
  std::function<void(std::uint8_t opcode, std::uint64_t offset)> on_record;
};

// Random-access bytes: a file (pread) or memory.
class ByteSource {
 public:
  virtual ~ByteSource() = default;
  virtual std::uint64_t size() const = 0;
  // Reads exactly n bytes at offset into out; false on an I/O error.
  virtual bool read(std::uint64_t offset, std::size_t n, std::string* out) const = 0;
};

// Reads `source` (named `name` in errors) front to back.
Status read_mcap(const ByteSource& source, const std::string& name, const McapVisitor& visitor,
                 const McapLimits& limits = {});
Status read_mcap_file(const std::string& path, const McapVisitor& visitor, const McapLimits& limits = {});
Status read_mcap_bytes(std::string_view bytes, const std::string& name, const McapVisitor& visitor,
                       const McapLimits& limits = {});

}  // namespace fleetmap::rosbag
