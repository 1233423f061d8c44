// An MCAP writer (https://mcap.dev/spec, version 0) for the exporter and the
// tests: optional chunks (none, zstd or lz4 frame) each followed by its
// Message Index records, and on close the Data End record (with the data
// section's CRC-32), a summary (Schemas, Channels, Statistics, Chunk
// Indexes, Attachment and Metadata Indexes), Summary Offsets and the Footer.
// Together with attachments, metadata and a raw record for private opcodes
// this writes every record type the spec defines.
//
// Thread safety: one thread at a time.
#pragma once

#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::rosbag {

struct McapWriterOptions {
  std::string profile = "ros2";
  bool chunked = true;
  std::string compression = "zstd";      // "", "zstd" or "lz4" (chunked only)
  std::uint64_t chunk_bytes = 4u << 20;  // a chunk is closed once it holds this much
  bool summary = true;
};

class McapWriter {
 public:
  static Result<McapWriter> open(const std::string& path, const McapWriterOptions& options = {});
  McapWriter(McapWriter&& other) noexcept;
  McapWriter& operator=(McapWriter&&) = delete;
  ~McapWriter();

  std::uint16_t add_schema(const std::string& name, const std::string& encoding, const std::string& data);
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata = {});
  Status write_message(std::uint16_t channel_id, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
                       std::string_view data);
  Status write_attachment(const std::string& name, const std::string& media_type, std::string_view data,
                          std::uint64_t log_time_ns);
  Status write_metadata(const std::string& name, const std::map<std::string, std::string>& entries);
  // Any record (a private opcode 0x80-0xFF, say) into the data section.
  Status write_raw_record(std::uint8_t opcode, std::string_view content);
  Status close();

 private:
  McapWriter() = default;
  Status flush_chunk();
  Status emit(std::uint8_t opcode, std::string_view content);  // to the file
  void record_into_chunk(std::uint8_t opcode, std::string_view content);
  Status put(std::uint8_t opcode, std::string_view content);  // chunk or file

  struct ChunkIndexEntry {
    std::uint64_t start_ns, end_ns, offset, length, index_length, compressed, uncompressed;
    std::map<std::uint16_t, std::uint64_t> index_offsets;
  };
  struct IndexEntry {
    std::uint64_t offset, length, log_ns, create_ns, size;
    std::string name, media_type;
  };

  std::FILE* file_ = nullptr;
  std::string path_;
  McapWriterOptions options_;
  std::uint64_t offset_ = 0;
  unsigned long data_crc_ = 0;
  std::vector<std::string> schema_records_, channel_records_;
  std::string chunk_;
  std::uint64_t chunk_start_ns_ = 0, chunk_end_ns_ = 0;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_message_index_;
  std::vector<ChunkIndexEntry> chunk_indexes_;
  std::vector<IndexEntry> attachment_indexes_, metadata_indexes_;
  std::map<std::uint16_t, std::uint64_t> channel_counts_;
  std::uint64_t message_count_ = 0, first_ns_ = UINT64_MAX, last_ns_ = 0;
  std::uint32_t sequence_ = 0;
  bool data_done_ = false;  // the Data End record is written: the CRC is complete
  bool closed_ = false;
};

}  // namespace fleetmap::rosbag
