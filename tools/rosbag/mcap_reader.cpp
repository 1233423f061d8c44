#include "tools/rosbag/mcap_reader.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#include <cstring>
#include <memory>

#include "tools/rosbag/lz4_frame.hpp"
#include "tools/rosbag/mcap_format.hpp"

namespace fleetmap::rosbag {

namespace {

using namespace mcap;

std::string at(const std::string& name, std::uint64_t offset) {
  return name + " at byte " + std::to_string(offset) + ": ";
}

// Bounds-checked little-endian fields of one record's content.
class Fields {
 public:
  explicit Fields(std::string_view b) : b_(b) {}
  bool ok() const { return ok_; }
  std::uint64_t le(int n) {
    if (!need(static_cast<std::size_t>(n))) return 0;
    std::uint64_t v = 0;
    for (int i = n; i-- > 0;) v = (v << 8) | static_cast<unsigned char>(b_[pos_ + static_cast<std::size_t>(i)]);
    pos_ += static_cast<std::size_t>(n);
    return v;
  }
  std::uint8_t u8() { return static_cast<std::uint8_t>(le(1)); }
  std::uint16_t u16() { return static_cast<std::uint16_t>(le(2)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(le(4)); }
  std::uint64_t u64() { return le(8); }
  std::string_view bytes(std::uint64_t n) {
    if (!need(n)) return {};
    const std::string_view v = b_.substr(pos_, static_cast<std::size_t>(n));
    pos_ += static_cast<std::size_t>(n);
    return v;
  }
  std::string string() { return std::string(bytes(u32())); }
  std::string_view rest() { return bytes(b_.size() - pos_); }
  // Map<string, string>: u32 byte length, then key/value strings.
  std::map<std::string, std::string> string_map() {
    Fields m(bytes(u32()));
    std::map<std::string, std::string> out;
    while (ok_ && m.ok() && m.pos_ < m.b_.size()) {
      std::string k = m.string();
      std::string v = m.string();
      out.emplace(std::move(k), std::move(v));
    }
    ok_ = ok_ && m.ok();
    return out;
  }
  // An array or map whose entries have a fixed size: skips it, checking the size.
  void fixed_entries(std::size_t entry_bytes) {
    const std::string_view v = bytes(u32());
    if (ok_ && v.size() % entry_bytes != 0) ok_ = false;
  }

 private:
  bool need(std::uint64_t n) {
    if (!ok_ || n > b_.size() - pos_) ok_ = false;
    return ok_;
  }
  std::string_view b_;
  std::size_t pos_ = 0;
  bool ok_ = true;
};

const char* opcode_name(std::uint8_t op) {
  switch (op) {
    case kHeader: return "Header";
    case kFooter: return "Footer";
    case kSchema: return "Schema";
    case kChannel: return "Channel";
    case kMessage: return "Message";
    case kChunk: return "Chunk";
    case kMessageIndex: return "Message Index";
    case kChunkIndex: return "Chunk Index";
    case kAttachment: return "Attachment";
    case kMetadata: return "Metadata";
    case kDataEnd: return "Data End";
    case kAttachmentIndex: return "Attachment Index";
    case kMetadataIndex: return "Metadata Index";
    case kStatistics: return "Statistics";
    case kSummaryOffset: return "Summary Offset";
  }
  return "unknown";
}

class Reader {
 public:
  Reader(const std::string& name, const McapVisitor& v, const McapLimits& l) : name_(name), visitor_(v), limits_(l) {}

  Status run(const ByteSource& src) {
    const std::uint64_t size = src.size();
    std::string prefix;
    if (size < kMagic.size() || !src.read(0, kMagic.size(), &prefix) || prefix != kMagic) {
      return InvalidArgument(name_ + ": not an MCAP file (no leading magic)");
    }
    data_crc_ = crc32(0L, reinterpret_cast<const Bytef*>(prefix.data()), static_cast<uInt>(prefix.size()));
    std::uint64_t pos = kMagic.size();
    bool first = true;
    for (;;) {
      if (pos == size) return DataLoss(at(name_, pos) + "file ends without a Footer record (truncated)");
      if (size - pos < kRecordPrefixBytes) {
        return DataLoss(at(name_, pos) + "truncated record header (" + std::to_string(size - pos) + " bytes left)");
      }
      if (!src.read(pos, kRecordPrefixBytes, &prefix)) return Unavailable(at(name_, pos) + "read error");
      const auto op = static_cast<std::uint8_t>(prefix[0]);
      std::uint64_t len = 0;
      for (int i = 8; i >= 1; --i) len = (len << 8) | static_cast<unsigned char>(prefix[static_cast<std::size_t>(i)]);
      const std::uint64_t left = size - pos - kRecordPrefixBytes;
      if (len > left) {
        return DataLoss(at(name_, pos) + opcode_name(op) + " record of " + std::to_string(len) + " bytes, only " +
                        std::to_string(left) + " left (truncated)");
      }
      if (len > limits_.max_record_bytes) {
        return ResourceExhausted(at(name_, pos) + opcode_name(op) + " record of " + std::to_string(len) +
                                 " bytes exceeds the limit of " + std::to_string(limits_.max_record_bytes));
      }
      if (first && op != kHeader) return InvalidArgument(at(name_, pos) + "the first record is not a Header");
      first = false;
      if (!src.read(pos + kRecordPrefixBytes, static_cast<std::size_t>(len), &content_)) {
        return Unavailable(at(name_, pos) + "read error");
      }
      if (visitor_.on_record) visitor_.on_record(op, pos);
      if (op == kFooter) {
        FLEETMAP_RETURN_IF_ERROR(parse_top(op, pos));
        const std::uint64_t end = pos + kRecordPrefixBytes + len;
        std::string suffix;
        if (size - end != kMagic.size() || !src.read(end, kMagic.size(), &suffix) || suffix != kMagic) {
          return DataLoss(at(name_, end) + "no trailing magic after the Footer");
        }
        return Status::Ok();
      }
      if (in_data_) {
        if (op == kDataEnd) {
          Fields f(content_);
          const std::uint32_t stored = f.u32();
          if (!f.ok()) return malformed(op, pos);
          if (stored != 0 && stored != data_crc_) {
            return DataLoss(at(name_, pos) + "data section CRC mismatch (stored " + std::to_string(stored) +
                            ", computed " + std::to_string(data_crc_) + ")");
          }
          in_data_ = false;
        } else {
          data_crc_ = crc32(data_crc_, reinterpret_cast<const Bytef*>(prefix.data()), static_cast<uInt>(prefix.size()));
          data_crc_ = crc32_z(data_crc_, reinterpret_cast<const Bytef*>(content_.data()), content_.size());
        }
      }
      FLEETMAP_RETURN_IF_ERROR(parse_top(op, pos));
      pos += kRecordPrefixBytes + len;
    }
  }

 private:
  Status malformed(std::uint8_t op, std::uint64_t offset) const {
    return InvalidArgument(at(name_, offset) + "malformed " + opcode_name(op) + " record (a length exceeds it)");
  }

  // A record of the file itself (not inside a chunk).
  Status parse_top(std::uint8_t op, std::uint64_t offset) {
    if (op == kChunk) return parse_chunk(offset);
    return parse_record(op, content_, offset, offset);
  }

  // `chunk_offset` is the record's own offset for top-level records, the
  // chunk's for records inside one.
  Status parse_record(std::uint8_t op, std::string_view content, std::uint64_t offset, std::uint64_t chunk_offset) {
    Fields f(content);
    switch (op) {
      case kHeader:
        f.string();  // profile ("ros2", "ros1", ...)
        f.string();  // library
        break;
      case kFooter:
        f.u64();  // summary_start
        f.u64();  // summary_offset_start
        f.u32();  // summary_crc
        break;
      case kSchema: {
        const std::uint16_t id = f.u16();
        std::string name = f.string();
        std::string encoding = f.string();
        f.bytes(f.u32());
        if (!f.ok()) return malformed(op, offset);
        if (id == 0) return InvalidArgument(at(name_, offset) + "Schema id 0 is reserved");
        schemas_[id] = {std::move(name), std::move(encoding)};
        return Status::Ok();
      }
      case kChannel: {
        McapChannel c;
        c.id = f.u16();
        const std::uint16_t schema_id = f.u16();
        c.topic = f.string();
        c.message_encoding = f.string();
        c.metadata = f.string_map();
        if (!f.ok()) return malformed(op, offset);
        if (schema_id != 0) {
          const auto s = schemas_.find(schema_id);
          if (s == schemas_.end()) {
            return InvalidArgument(at(name_, offset) + "Channel " + std::to_string(c.id) + " names unknown schema " +
                                   std::to_string(schema_id));
          }
          c.schema_name = s->second.first;
          c.schema_encoding = s->second.second;
        }
        if (channels_.count(c.id) != 0) return Status::Ok();  // repeated in chunks and the summary
        auto [it, inserted] = channels_.emplace(c.id, std::move(c));
        (void)inserted;
        if (visitor_.on_channel) return visitor_.on_channel(it->second);
        return Status::Ok();
      }
      case kMessage: {
        McapMessage m;
        const std::uint16_t channel_id = f.u16();
        m.sequence = f.u32();
        m.log_time_ns = f.u64();
        m.publish_time_ns = f.u64();
        m.data = f.rest();
        m.file_offset = chunk_offset;
        if (!f.ok()) return malformed(op, offset);
        const auto c = channels_.find(channel_id);
        if (c == channels_.end()) {
          return InvalidArgument(at(name_, offset) + "Message on unknown channel " + std::to_string(channel_id));
        }
        m.channel = &c->second;
        if (visitor_.on_message) return visitor_.on_message(m).with_context(at(name_, offset) + c->second.topic);
        return Status::Ok();
      }
      case kMessageIndex:
        f.u16();
        f.fixed_entries(16);  // (log_time u64, offset u64)
        break;
      case kChunkIndex:
        for (int i = 0; i < 4; ++i) f.u64();  // start/end time, chunk offset, chunk length
        f.fixed_entries(10);                  // channel id u16 -> message index offset u64
        f.u64();                              // message_index_length
        f.string();                           // compression
        f.u64();                              // compressed_size
        f.u64();                              // uncompressed_size
        break;
      case kAttachment: {
        f.u64();  // log_time
        f.u64();  // create_time
        f.string();
        f.string();
        f.bytes(f.u64());
        const std::size_t covered = content.size() >= 4 ? content.size() - 4 : 0;
        const std::uint32_t stored = f.u32();
        if (f.ok() && stored != 0) {
          const auto crc =
              static_cast<std::uint32_t>(crc32_z(0L, reinterpret_cast<const Bytef*>(content.data()), covered));
          if (crc != stored) return DataLoss(at(name_, offset) + "Attachment CRC mismatch");
        }
        break;
      }
      case kMetadata:
        f.string();
        f.string_map();
        break;
      case kDataEnd: f.u32(); break;
      case kAttachmentIndex:
        for (int i = 0; i < 5; ++i) f.u64();  // offset, length, log/create time, data size
        f.string();
        f.string();
        break;
      case kMetadataIndex:
        f.u64();
        f.u64();
        f.string();
        break;
      case kStatistics:
        f.u64();                              // message_count
        f.u16();                              // schema_count
        for (int i = 0; i < 4; ++i) f.u32();  // channel, attachment, metadata, chunk counts
        f.u64();
        f.u64();
        f.fixed_entries(10);  // channel id u16 -> message count u64
        break;
      case kSummaryOffset:
        f.u8();
        f.u64();
        f.u64();
        break;
      case kChunk: return InvalidArgument(at(name_, offset) + "a Chunk inside a Chunk");
      default: return Status::Ok();  // unknown or private opcode: skipped, as the spec says
    }
    if (!f.ok()) return malformed(op, offset);
    return Status::Ok();
  }

  Status parse_chunk(std::uint64_t offset) {
    Fields f(content_);
    f.u64();  // message_start_time
    f.u64();  // message_end_time
    const std::uint64_t uncompressed_size = f.u64();
    const std::uint32_t uncompressed_crc = f.u32();
    const std::string compression = f.string();
    const std::string_view records = f.bytes(f.u64());
    if (!f.ok()) return malformed(kChunk, offset);
    if (uncompressed_size > limits_.max_chunk_bytes) {
      return ResourceExhausted(at(name_, offset) + "Chunk of " + std::to_string(uncompressed_size) +
                               " bytes uncompressed exceeds the limit of " + std::to_string(limits_.max_chunk_bytes));
    }
    std::string_view plain;
    if (compression.empty()) {
      if (records.size() != uncompressed_size)
        return DataLoss(at(name_, offset) + "Chunk size does not match its records");
      plain = records;
    } else {
      chunk_.resize(static_cast<std::size_t>(uncompressed_size));
      FLEETMAP_RETURN_IF_ERROR(decompress(compression, records, offset));
      plain = chunk_;
    }
    if (uncompressed_crc != 0) {
      const auto crc =
          static_cast<std::uint32_t>(crc32_z(0L, reinterpret_cast<const Bytef*>(plain.data()), plain.size()));
      if (crc != uncompressed_crc) return DataLoss(at(name_, offset) + "Chunk CRC mismatch after decompression");
    }
    std::uint64_t pos = 0;
    while (pos < plain.size()) {
      const std::uint64_t inner = offset;  // errors inside a chunk name the chunk and the offset within
      if (plain.size() - pos < kRecordPrefixBytes) {
        return DataLoss(at(name_, inner) + "Chunk: truncated record header at byte " + std::to_string(pos) +
                        " of its records");
      }
      const auto op = static_cast<std::uint8_t>(plain[pos]);
      std::uint64_t len = 0;
      for (int i = 8; i >= 1; --i)
        len = (len << 8) | static_cast<unsigned char>(plain[pos + static_cast<std::uint64_t>(i)]);
      if (len > plain.size() - pos - kRecordPrefixBytes) {
        return DataLoss(at(name_, inner) + "Chunk: " + opcode_name(op) + " record at byte " + std::to_string(pos) +
                        " of its records overruns the chunk");
      }
      if (visitor_.on_record) visitor_.on_record(op, offset);
      const std::string_view body = plain.substr(pos + kRecordPrefixBytes, len);
      const Status s = parse_record(op, body, offset, offset);
      if (!s.ok()) return s.with_context("record at byte " + std::to_string(pos) + " of the Chunk");
      pos += kRecordPrefixBytes + len;
    }
    return Status::Ok();
  }

  Status decompress(const std::string& compression, std::string_view in, std::uint64_t offset) {
    const std::string fail = at(name_, offset) + "Chunk fails to decompress (" + compression + "): ";
    if (compression == "zstd") {
      const std::size_t n = ZSTD_decompress(chunk_.data(), chunk_.size(), in.data(), in.size());
      if (ZSTD_isError(n)) return DataLoss(fail + ZSTD_getErrorName(n));
      if (n != chunk_.size()) return DataLoss(fail + "size differs from the stated uncompressed size");
      return Status::Ok();
    }
    if (compression == "lz4") return lz4_frame_decompress(in, chunk_.data(), chunk_.size(), fail);
    return Unimplemented(at(name_, offset) + "Chunk compression '" + compression +
                         "' is not supported (zstd, lz4, none)");
  }

  const std::string& name_;
  const McapVisitor& visitor_;
  const McapLimits& limits_;
  std::map<std::uint16_t, std::pair<std::string, std::string>> schemas_;
  std::map<std::uint16_t, McapChannel> channels_;
  std::string content_, chunk_;
  bool in_data_ = true;
  uLong data_crc_ = 0;
};

class FileSource final : public ByteSource {
 public:
  explicit FileSource(int fd, std::uint64_t size) : fd_(fd), size_(size) {}
  ~FileSource() override { ::close(fd_); }
  std::uint64_t size() const override { return size_; }
  bool read(std::uint64_t offset, std::size_t n, std::string* out) const override {
    out->resize(n);
    std::size_t done = 0;
    while (done < n) {
      const ssize_t r = ::pread(fd_, out->data() + done, n - done, static_cast<off_t>(offset + done));
      if (r <= 0) return false;
      done += static_cast<std::size_t>(r);
    }
    return true;
  }

 private:
  int fd_;
  std::uint64_t size_;
};

class MemorySource final : public ByteSource {
 public:
  explicit MemorySource(std::string_view b) : b_(b) {}
  std::uint64_t size() const override { return b_.size(); }
  bool read(std::uint64_t offset, std::size_t n, std::string* out) const override {
    if (offset > b_.size() || n > b_.size() - offset) return false;
    out->assign(b_.data() + offset, n);
    return true;
  }

 private:
  std::string_view b_;
};

}  // namespace

Status read_mcap(const ByteSource& source, const std::string& name, const McapVisitor& visitor,
                 const McapLimits& limits) {
  Reader reader(name, visitor, limits);
  return reader.run(source);
}

Status read_mcap_file(const std::string& path, const McapVisitor& visitor, const McapLimits& limits) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return NotFound("cannot open " + path + ": " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    return Unavailable("cannot stat " + path);
  }
  FileSource source(fd, static_cast<std::uint64_t>(st.st_size));
  return read_mcap(source, path, visitor, limits);
}

Status read_mcap_bytes(std::string_view bytes, const std::string& name, const McapVisitor& visitor,
                       const McapLimits& limits) {
  MemorySource source(bytes);
  return read_mcap(source, name, visitor, limits);
}

}  // namespace fleetmap::rosbag
