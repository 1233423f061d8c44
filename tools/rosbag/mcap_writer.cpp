#include "tools/rosbag/mcap_writer.hpp"

#include <lz4frame.h>
#include <zlib.h>
#include <zstd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "tools/rosbag/mcap_format.hpp"

namespace fleetmap::rosbag {

namespace {

using namespace mcap;

void le(std::string& out, std::uint64_t v, int n) {
  for (int i = 0; i < n; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void str(std::string& out, std::string_view s) {
  le(out, s.size(), 4);
  out.append(s);
}
void string_map(std::string& out, const std::map<std::string, std::string>& m) {
  std::string body;
  for (const auto& [k, v] : m) {
    str(body, k);
    str(body, v);
  }
  str(out, body);
}
std::string prefix(std::uint8_t opcode, std::uint64_t len) {
  std::string p(1, static_cast<char>(opcode));
  le(p, len, 8);
  return p;
}

}  // namespace

Result<McapWriter> McapWriter::open(const std::string& path, const McapWriterOptions& options) {
  if (options.compression != "" && options.compression != "zstd" && options.compression != "lz4") {
    return InvalidArgument("MCAP compression must be zstd, lz4 or empty, not " + options.compression);
  }
  McapWriter w;
  w.path_ = path;
  w.options_ = options;
  w.file_ = std::fopen(path.c_str(), "wb");
  if (w.file_ == nullptr) return InvalidArgument("cannot create " + path + ": " + std::strerror(errno));
  if (std::fwrite(kMagic.data(), 1, kMagic.size(), w.file_) != kMagic.size())
    return Unavailable("cannot write " + path);
  w.offset_ = kMagic.size();
  w.data_crc_ = crc32(0L, reinterpret_cast<const Bytef*>(kMagic.data()), static_cast<uInt>(kMagic.size()));
  std::string header;
  str(header, options.profile);
  str(header, "fleetmap");
  FLEETMAP_RETURN_IF_ERROR(w.emit(kHeader, header));
  return w;
}

McapWriter::McapWriter(McapWriter&& o) noexcept
    : file_(o.file_),
      path_(std::move(o.path_)),
      options_(std::move(o.options_)),
      offset_(o.offset_),
      data_crc_(o.data_crc_),
      schema_records_(std::move(o.schema_records_)),
      channel_records_(std::move(o.channel_records_)),
      chunk_(std::move(o.chunk_)),
      chunk_start_ns_(o.chunk_start_ns_),
      chunk_end_ns_(o.chunk_end_ns_),
      chunk_message_index_(std::move(o.chunk_message_index_)),
      chunk_indexes_(std::move(o.chunk_indexes_)),
      attachment_indexes_(std::move(o.attachment_indexes_)),
      metadata_indexes_(std::move(o.metadata_indexes_)),
      channel_counts_(std::move(o.channel_counts_)),
      message_count_(o.message_count_),
      first_ns_(o.first_ns_),
      last_ns_(o.last_ns_),
      sequence_(o.sequence_),
      data_done_(o.data_done_),
      closed_(o.closed_) {
  o.file_ = nullptr;
}

McapWriter::~McapWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

Status McapWriter::emit(std::uint8_t opcode, std::string_view content) {
  const std::string p = prefix(opcode, content.size());
  if (std::fwrite(p.data(), 1, p.size(), file_) != p.size() ||
      std::fwrite(content.data(), 1, content.size(), file_) != content.size()) {
    return Unavailable("cannot write " + path_);
  }
  if (opcode == kDataEnd) data_done_ = true;
  if (!data_done_) {
    data_crc_ = crc32(data_crc_, reinterpret_cast<const Bytef*>(p.data()), static_cast<uInt>(p.size()));
    data_crc_ = crc32_z(data_crc_, reinterpret_cast<const Bytef*>(content.data()), content.size());
  }
  offset_ += p.size() + content.size();
  return Status::Ok();
}

void McapWriter::record_into_chunk(std::uint8_t opcode, std::string_view content) {
  chunk_ += prefix(opcode, content.size());
  chunk_.append(content);
}

Status McapWriter::put(std::uint8_t opcode, std::string_view content) {
  if (options_.chunked) {
    record_into_chunk(opcode, content);
    return Status::Ok();
  }
  return emit(opcode, content);
}

std::uint16_t McapWriter::add_schema(const std::string& name, const std::string& encoding, const std::string& data) {
  const auto id = static_cast<std::uint16_t>(schema_records_.size() + 1);
  std::string r;
  le(r, id, 2);
  str(r, name);
  str(r, encoding);
  str(r, data);
  schema_records_.push_back(r);
  (void)put(kSchema, r);
  return id;
}

std::uint16_t McapWriter::add_channel(std::uint16_t schema_id, const std::string& topic,
                                      const std::string& message_encoding,
                                      const std::map<std::string, std::string>& metadata) {
  const auto id = static_cast<std::uint16_t>(channel_records_.size() + 1);
  std::string r;
  le(r, id, 2);
  le(r, schema_id, 2);
  str(r, topic);
  str(r, message_encoding);
  string_map(r, metadata);
  channel_records_.push_back(r);
  (void)put(kChannel, r);
  return id;
}

Status McapWriter::write_message(std::uint16_t channel_id, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
                                 std::string_view data) {
  if (file_ == nullptr || closed_) return FailedPrecondition("MCAP writer is closed");
  std::string r;
  le(r, channel_id, 2);
  le(r, sequence_++, 4);
  le(r, log_time_ns, 8);
  le(r, publish_time_ns, 8);
  r.append(data);
  ++message_count_;
  ++channel_counts_[channel_id];
  first_ns_ = std::min(first_ns_, log_time_ns);
  last_ns_ = std::max(last_ns_, log_time_ns);
  if (!options_.chunked) return emit(kMessage, r);
  if (chunk_message_index_.empty()) chunk_start_ns_ = chunk_end_ns_ = log_time_ns;
  chunk_start_ns_ = std::min(chunk_start_ns_, log_time_ns);
  chunk_end_ns_ = std::max(chunk_end_ns_, log_time_ns);
  chunk_message_index_[channel_id].emplace_back(log_time_ns, chunk_.size());
  record_into_chunk(kMessage, r);
  if (chunk_.size() >= options_.chunk_bytes) return flush_chunk();
  return Status::Ok();
}

Status McapWriter::flush_chunk() {
  if (!options_.chunked || chunk_.empty()) return Status::Ok();
  std::string compressed;
  if (options_.compression == "zstd") {
    compressed.resize(ZSTD_compressBound(chunk_.size()));
    const std::size_t n = ZSTD_compress(compressed.data(), compressed.size(), chunk_.data(), chunk_.size(), 3);
    if (ZSTD_isError(n)) return Internal(std::string("zstd: ") + ZSTD_getErrorName(n));
    compressed.resize(n);
  } else if (options_.compression == "lz4") {
    compressed.resize(LZ4F_compressFrameBound(chunk_.size(), nullptr));
    const std::size_t n =
        LZ4F_compressFrame(compressed.data(), compressed.size(), chunk_.data(), chunk_.size(), nullptr);
    if (LZ4F_isError(n)) return Internal(std::string("lz4: ") + LZ4F_getErrorName(n));
    compressed.resize(n);
  } else {
    compressed = chunk_;
  }
  std::string r;
  le(r, chunk_start_ns_, 8);
  le(r, chunk_end_ns_, 8);
  le(r, chunk_.size(), 8);
  le(r, crc32_z(0L, reinterpret_cast<const Bytef*>(chunk_.data()), chunk_.size()), 4);
  str(r, options_.compression);
  le(r, compressed.size(), 8);
  r += compressed;
  ChunkIndexEntry entry{chunk_start_ns_, chunk_end_ns_, offset_, 9 + r.size(), 0, compressed.size(), chunk_.size(), {}};
  FLEETMAP_RETURN_IF_ERROR(emit(kChunk, r));
  const std::uint64_t index_start = offset_;
  for (const auto& [channel, entries] : chunk_message_index_) {
    entry.index_offsets[channel] = offset_;
    std::string body;
    for (const auto& [t, off] : entries) {
      le(body, t, 8);
      le(body, off, 8);
    }
    std::string mi;
    le(mi, channel, 2);
    str(mi, body);
    FLEETMAP_RETURN_IF_ERROR(emit(kMessageIndex, mi));
  }
  entry.index_length = offset_ - index_start;
  chunk_indexes_.push_back(std::move(entry));
  chunk_.clear();
  chunk_message_index_.clear();
  return Status::Ok();
}

Status McapWriter::write_attachment(const std::string& name, const std::string& media_type, std::string_view data,
                                    std::uint64_t log_time_ns) {
  FLEETMAP_RETURN_IF_ERROR(flush_chunk());
  std::string r;
  le(r, log_time_ns, 8);
  le(r, log_time_ns, 8);
  str(r, name);
  str(r, media_type);
  le(r, data.size(), 8);
  r.append(data);
  le(r, crc32_z(0L, reinterpret_cast<const Bytef*>(r.data()), r.size()), 4);
  attachment_indexes_.push_back({offset_, 9 + r.size(), log_time_ns, log_time_ns, data.size(), name, media_type});
  return emit(kAttachment, r);
}

Status McapWriter::write_metadata(const std::string& name, const std::map<std::string, std::string>& entries) {
  FLEETMAP_RETURN_IF_ERROR(flush_chunk());
  std::string r;
  str(r, name);
  string_map(r, entries);
  metadata_indexes_.push_back({offset_, 9 + r.size(), 0, 0, 0, name, {}});
  return emit(kMetadata, r);
}

Status McapWriter::write_raw_record(std::uint8_t opcode, std::string_view content) {
  FLEETMAP_RETURN_IF_ERROR(flush_chunk());
  return emit(opcode, content);
}

Status McapWriter::close() {
  if (file_ == nullptr || closed_) return FailedPrecondition("MCAP writer is closed");
  FLEETMAP_RETURN_IF_ERROR(flush_chunk());
  std::string data_end;
  le(data_end, data_crc_, 4);
  FLEETMAP_RETURN_IF_ERROR(emit(kDataEnd, data_end));

  std::uint64_t summary_start = 0, summary_offset_start = 0;
  if (options_.summary) {
    summary_start = offset_;
    struct Group {
      std::uint8_t opcode;
      std::uint64_t start, length;
    };
    std::vector<Group> groups;
    auto group = [&](std::uint8_t opcode, const std::vector<std::string>& records) -> Status {
      if (records.empty()) return Status::Ok();
      const std::uint64_t start = offset_;
      for (const auto& r : records) FLEETMAP_RETURN_IF_ERROR(emit(opcode, r));
      groups.push_back({opcode, start, offset_ - start});
      return Status::Ok();
    };
    FLEETMAP_RETURN_IF_ERROR(group(kSchema, schema_records_));
    FLEETMAP_RETURN_IF_ERROR(group(kChannel, channel_records_));
    std::string stats;
    le(stats, message_count_, 8);
    le(stats, schema_records_.size(), 2);
    le(stats, channel_records_.size(), 4);
    le(stats, attachment_indexes_.size(), 4);
    le(stats, metadata_indexes_.size(), 4);
    le(stats, chunk_indexes_.size(), 4);
    le(stats, message_count_ == 0 ? 0 : first_ns_, 8);
    le(stats, last_ns_, 8);
    std::string counts;
    for (const auto& [channel, n] : channel_counts_) {
      le(counts, channel, 2);
      le(counts, n, 8);
    }
    str(stats, counts);
    FLEETMAP_RETURN_IF_ERROR(group(kStatistics, {stats}));
    std::vector<std::string> records;
    for (const auto& c : chunk_indexes_) {
      std::string r;
      le(r, c.start_ns, 8);
      le(r, c.end_ns, 8);
      le(r, c.offset, 8);
      le(r, c.length, 8);
      std::string offsets;
      for (const auto& [channel, off] : c.index_offsets) {
        le(offsets, channel, 2);
        le(offsets, off, 8);
      }
      str(r, offsets);
      le(r, c.index_length, 8);
      str(r, options_.compression);
      le(r, c.compressed, 8);
      le(r, c.uncompressed, 8);
      records.push_back(std::move(r));
    }
    FLEETMAP_RETURN_IF_ERROR(group(kChunkIndex, records));
    records.clear();
    for (const auto& a : attachment_indexes_) {
      std::string r;
      for (std::uint64_t v : {a.offset, a.length, a.log_ns, a.create_ns, a.size}) le(r, v, 8);
      str(r, a.name);
      str(r, a.media_type);
      records.push_back(std::move(r));
    }
    FLEETMAP_RETURN_IF_ERROR(group(kAttachmentIndex, records));
    records.clear();
    for (const auto& m : metadata_indexes_) {
      std::string r;
      le(r, m.offset, 8);
      le(r, m.length, 8);
      str(r, m.name);
      records.push_back(std::move(r));
    }
    FLEETMAP_RETURN_IF_ERROR(group(kMetadataIndex, records));
    summary_offset_start = offset_;
    for (const auto& g : groups) {
      std::string r(1, static_cast<char>(g.opcode));
      le(r, g.start, 8);
      le(r, g.length, 8);
      FLEETMAP_RETURN_IF_ERROR(emit(kSummaryOffset, r));
    }
  }
  std::string footer;
  le(footer, summary_start, 8);
  le(footer, summary_offset_start, 8);
  le(footer, 0, 4);  // summary CRC not computed (0, as the spec allows)
  FLEETMAP_RETURN_IF_ERROR(emit(kFooter, footer));
  if (std::fwrite(kMagic.data(), 1, kMagic.size(), file_) != kMagic.size()) return Unavailable("cannot write " + path_);
  closed_ = true;
  const bool failed = std::fclose(file_) != 0;
  file_ = nullptr;
  if (failed) return Unavailable("cannot close " + path_);
  return Status::Ok();
}

}  // namespace fleetmap::rosbag
