#include "tools/rosbag/ros1_bag_records.hpp"

#include <bzlib.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string_view>
#include <vector>

#include "tools/rosbag/lz4_frame.hpp"

namespace fleetmap::rosbag {

namespace {

constexpr std::string_view kMagic = "#ROSBAG V2.0\n";
constexpr std::uint8_t kOpMessageData = 0x02, kOpBagHeader = 0x03, kOpIndexData = 0x04, kOpChunk = 0x05,
                       kOpChunkInfo = 0x06, kOpConnection = 0x07;

std::string at(const std::string& path, std::uint64_t offset) {
  return path + " at byte " + std::to_string(offset) + ": ";
}

const char* op_name(std::uint8_t op) {
  switch (op) {
    case kOpMessageData: return "message data";
    case kOpBagHeader: return "bag header";
    case kOpIndexData: return "index data";
    case kOpChunk: return "chunk";
    case kOpChunkInfo: return "chunk info";
    case kOpConnection: return "connection";
    default: return "unknown";
  }
}

std::string op_hex(std::uint8_t op) {
  char text[8];
  std::snprintf(text, sizeof text, "0x%02x", static_cast<unsigned>(op));
  return text;
}

std::uint32_t u32(const char* p) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

std::uint64_t u64(std::string_view v) {
  std::uint64_t x = 0;
  for (int i = 7; i >= 0; --i) x = (x << 8) | static_cast<unsigned char>(v[static_cast<std::size_t>(i)]);
  return x;
}

// The fields of one record header that the walk needs.
struct RecordHeader {
  std::optional<std::uint8_t> op;
  std::string compression;
  std::optional<std::uint32_t> chunk_size;
  std::optional<std::uint64_t> index_pos;
};

// Parses "u32 len, name=value" fields; `where` prefixes errors.
Status parse_header(std::string_view h, const std::string& where, RecordHeader& out) {
  std::size_t pos = 0;
  while (pos < h.size()) {
    if (h.size() - pos < 4) return DataLoss(where + "record header ends inside a field length");
    const std::uint32_t len = u32(h.data() + pos);
    if (len > h.size() - pos - 4) {
      return DataLoss(where + "header field of " + std::to_string(len) + " bytes overruns the record header (" +
                      std::to_string(h.size() - pos - 4) + " bytes left)");
    }
    const std::string_view field = h.substr(pos + 4, len);
    const std::size_t eq = field.find('=');
    if (eq == std::string_view::npos) return DataLoss(where + "header field without '='");
    const std::string_view name = field.substr(0, eq), value = field.substr(eq + 1);
    auto sized = [&](std::size_t n) -> Status {
      if (value.size() != n) {
        return DataLoss(where + "header field '" + std::string(name) + "' has " + std::to_string(value.size()) +
                        " bytes, expected " + std::to_string(n));
      }
      return Status::Ok();
    };
    if (name == "op") {
      FLEETMAP_RETURN_IF_ERROR(sized(1));
      out.op = static_cast<std::uint8_t>(value[0]);
    } else if (name == "compression") {
      out.compression = std::string(value);
    } else if (name == "size") {
      FLEETMAP_RETURN_IF_ERROR(sized(4));
      out.chunk_size = u32(value.data());
    } else if (name == "index_pos") {
      FLEETMAP_RETURN_IF_ERROR(sized(8));
      out.index_pos = u64(value);
    }
    pos += 4 + len;
  }
  if (!out.op) return DataLoss(where + "record without an 'op' header field");
  return Status::Ok();
}

Status decompress(const RecordHeader& h, std::string_view in, std::vector<char>& out, const std::string& where) {
  out.resize(*h.chunk_size);
  const std::string fail = where + "chunk fails to decompress (" + h.compression + "): ";
  if (h.compression == "none") {
    if (in.size() != out.size()) return DataLoss(fail + "size differs from the stated size");
    std::memcpy(out.data(), in.data(), in.size());
    return Status::Ok();
  }
  if (h.compression == "lz4") return lz4_frame_decompress(in, out.data(), out.size(), fail);
  // bz2: one bzip2 stream.
  unsigned int n = static_cast<unsigned int>(out.size());
  const int rc = BZ2_bzBuffToBuffDecompress(out.data(), &n, const_cast<char*>(in.data()),
                                            static_cast<unsigned int>(in.size()), 0, 0);
  if (rc != BZ_OK) return DataLoss(fail + "libbz2 error " + std::to_string(rc));
  if (n != out.size()) return DataLoss(fail + "size differs from the stated uncompressed size");
  return Status::Ok();
}

// The message data and connection records inside a decompressed chunk.
Status walk_chunk(std::string_view plain, const std::string& where, Ros1BagCheck& check) {
  std::size_t pos = 0;
  while (pos < plain.size()) {
    const std::string inner = where + "record at byte " + std::to_string(pos) + " of the chunk: ";
    if (plain.size() - pos < 8) return DataLoss(inner + "cut by the chunk's end");
    const std::uint32_t header_len = u32(plain.data() + pos);
    if (header_len > plain.size() - pos - 8) return DataLoss(inner + "header overruns the chunk");
    RecordHeader h;
    FLEETMAP_RETURN_IF_ERROR(parse_header(plain.substr(pos + 4, header_len), inner, h));
    if (*h.op != kOpMessageData && *h.op != kOpConnection) {
      return DataLoss(inner + op_name(*h.op) + " record (op " + op_hex(*h.op) + ") inside a chunk");
    }
    const std::uint32_t data_len = u32(plain.data() + pos + 4 + header_len);
    if (data_len > plain.size() - pos - 8 - header_len) return DataLoss(inner + "data overruns the chunk");
    pos += 8 + static_cast<std::size_t>(header_len) + data_len;
    ++check.chunk_records;
  }
  return Status::Ok();
}

}  // namespace

Result<Ros1BagCheck> check_ros1_bag(const std::string& path, const Ros1BagCheckOptions& options) {
  std::error_code ec;
  const std::uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) return NotFound("bag " + path + " cannot be read: " + ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("bag " + path + " cannot be opened");
  std::string magic(kMagic.size(), '\0');
  in.read(magic.data(), static_cast<std::streamsize>(magic.size()));
  if (in.gcount() != static_cast<std::streamsize>(magic.size()) || magic != kMagic) {
    if (magic.rfind("#ROSBAG V", 0) == 0) {
      const std::size_t eol = magic.find('\n');
      return InvalidArgument(path + ": ROS bag format " + magic.substr(9, eol == std::string::npos ? 4 : eol - 9) +
                             " (only 2.0 is read)");
    }
    return InvalidArgument(path + ": not a ROS 1 bag (no \"#ROSBAG V2.0\" line)");
  }

  Ros1BagCheck check;
  std::optional<std::uint64_t> index_pos;
  std::string header, data;
  std::vector<char> plain;
  char prefix[4];
  for (std::uint64_t pos = kMagic.size(); pos < size;) {
    const std::string where = at(path, pos);
    const std::uint64_t left = size - pos;
    if (left < 4) return DataLoss(where + "record cut inside its header length (truncated)");
    in.seekg(static_cast<std::streamoff>(pos));
    in.read(prefix, 4);
    const std::uint32_t header_len = u32(prefix);
    if (header_len > options.max_header_bytes) {
      if (header_len > left - 4) {
        return DataLoss(where + "record header of " + std::to_string(header_len) + " bytes, only " +
                        std::to_string(left - 4) + " left (truncated or damaged)");
      }
      return ResourceExhausted(where + "record header of " + std::to_string(header_len) + " bytes exceeds the limit");
    }
    if (header_len + 8ull > left) {
      return DataLoss(where + "record header of " + std::to_string(header_len) + " bytes, only " +
                      std::to_string(left - 4) + " left (truncated)");
    }
    header.resize(header_len + 4);
    in.read(header.data(), static_cast<std::streamsize>(header.size()));
    if (!in) return DataLoss(where + "read error");
    RecordHeader h;
    FLEETMAP_RETURN_IF_ERROR(parse_header(std::string_view(header).substr(0, header_len), where, h));
    const std::uint32_t data_len = u32(header.data() + header_len);
    const std::uint64_t record_bytes = 8ull + header_len + data_len;
    if (record_bytes > left) {
      return DataLoss(where + op_name(*h.op) + " record of " + std::to_string(record_bytes) + " bytes, only " +
                      std::to_string(left) + " left (truncated)");
    }
    switch (*h.op) {
      case kOpBagHeader:
        if (!h.index_pos) return DataLoss(where + "bag header without index_pos");
        if (!index_pos) index_pos = *h.index_pos;
        break;
      case kOpChunk: {
        if (h.compression != "none" && h.compression != "bz2" && h.compression != "lz4") {
          return DataLoss(where + "chunk compression '" + h.compression + "' unknown (none, bz2, lz4)");
        }
        if (!h.chunk_size) return DataLoss(where + "chunk without a size field");
        if (*h.chunk_size > options.max_chunk_bytes) {
          return ResourceExhausted(where + "chunk of " + std::to_string(*h.chunk_size) +
                                   " uncompressed bytes exceeds the limit");
        }
        ++check.chunks;
        if (options.open_chunks) {
          data.resize(data_len);
          in.read(data.data(), static_cast<std::streamsize>(data.size()));
          if (!in) return DataLoss(where + "read error");
          FLEETMAP_RETURN_IF_ERROR(decompress(h, data, plain, where));
          FLEETMAP_RETURN_IF_ERROR(walk_chunk(std::string_view(plain.data(), plain.size()), where, check));
        }
        break;
      }
      case kOpMessageData:
      case kOpIndexData:
      case kOpChunkInfo:
      case kOpConnection: break;
      default: return DataLoss(where + "record with unknown op " + op_hex(*h.op));
    }
    ++check.records;
    pos += record_bytes;
  }
  const std::string first = at(path, kMagic.size());
  if (!index_pos) return DataLoss(first + "no bag header record");
  if (*index_pos == 0) {
    return DataLoss(first +
                    "the bag header has no index (index_pos 0: a recording cut short; `rosbag reindex` "
                    "repairs it)");
  }
  if (*index_pos >= size) {
    return DataLoss(first + "the bag header's index at byte " + std::to_string(*index_pos) + " is beyond the " +
                    std::to_string(size) + "-byte file (truncated)");
  }
  return check;
}

}  // namespace fleetmap::rosbag
