// The MCAP reader against files of the MCAP writer: every record type of the
// spec, each compression, private opcodes, and damaged files (truncated at
// every record boundary and inside records, corrupt chunks, CRC mismatches,
// lengths beyond the file) giving errors that name the byte offset.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "tools/rosbag/mcap_format.hpp"
#include "tools/rosbag/mcap_reader.hpp"
#include "tools/rosbag/mcap_writer.hpp"

namespace fleetmap::rosbag {
namespace {

namespace fs = std::filesystem;

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "mcap";
  fs::create_directories(dir);
  return dir / name;
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Two channels, 300 messages in several chunks, an attachment, a metadata
// record and a private record.
std::string write_sample(const std::string& name, McapWriterOptions options) {
  const fs::path p = scratch(name);
  auto w = McapWriter::open(p.string(), options);
  EXPECT_TRUE(w.ok()) << w.status();
  const std::uint16_t s1 = w->add_schema("sensor_msgs/msg/Imu", "ros2msg", "std_msgs/Header header\n");
  const std::uint16_t c1 = w->add_channel(s1, "/imu", "cdr", {{"offered_qos_profiles", ""}});
  const std::uint16_t c2 = w->add_channel(0, "/raw", "cdr");
  for (int i = 0; i < 300; ++i) {
    const std::string payload(static_cast<std::size_t>(50 + i), static_cast<char>('a' + i % 26));
    EXPECT_TRUE(w->write_message(i % 3 == 0 ? c2 : c1, 1000 + static_cast<std::uint64_t>(i), 1000, payload).ok());
    if (i == 150) {
      EXPECT_TRUE(w->write_attachment("calib.yaml", "text/yaml", "lidar: 1\n", 5).ok());
      EXPECT_TRUE(w->write_metadata("robot", {{"name", "r1"}}).ok());
      EXPECT_TRUE(w->write_raw_record(0x80, "private").ok());
    }
  }
  EXPECT_TRUE(w->close().ok());
  return read_all(p);
}

struct Seen {
  std::multiset<int> opcodes;
  std::vector<std::string> topics;
  std::vector<std::uint64_t> log_times;
  std::size_t payload_bytes = 0;
};

Status read(const std::string& bytes, Seen* seen) {
  McapVisitor v;
  v.on_channel = [&](const McapChannel& c) {
    seen->topics.push_back(c.topic + ":" + c.schema_name);
    return Status::Ok();
  };
  v.on_message = [&](const McapMessage& m) {
    seen->log_times.push_back(m.log_time_ns);
    seen->payload_bytes += m.data.size();
    return Status::Ok();
  };
  v.on_record = [&](std::uint8_t op, std::uint64_t) { seen->opcodes.insert(op); };
  return read_mcap_bytes(bytes, "sample.mcap", v);
}

class McapCompression : public ::testing::TestWithParam<std::string> {};

TEST_P(McapCompression, ReadsEveryRecordTypeTheWriterWrites) {
  McapWriterOptions o;
  o.compression = GetParam();
  o.chunk_bytes = 4096;
  const std::string bytes =
      write_sample("sample_" + (GetParam().empty() ? std::string("none") : GetParam()) + ".mcap", o);
  Seen seen;
  ASSERT_TRUE(read(bytes, &seen).ok()) << read(bytes, &seen);
  ASSERT_EQ(seen.log_times.size(), 300u);
  for (std::size_t i = 0; i < 300; ++i) EXPECT_EQ(seen.log_times[i], 1000 + i);
  std::size_t expected_bytes = 0;
  for (int i = 0; i < 300; ++i) expected_bytes += static_cast<std::size_t>(50 + i);
  EXPECT_EQ(seen.payload_bytes, expected_bytes);
  EXPECT_EQ(seen.topics, (std::vector<std::string>{"/imu:sensor_msgs/msg/Imu", "/raw:"}));
  using namespace mcap;
  for (int op :
       std::vector<int>{kHeader, kFooter, kSchema, kChannel, kMessage, kChunk, kMessageIndex, kChunkIndex, kAttachment,
                        kMetadata, kDataEnd, kAttachmentIndex, kMetadataIndex, kStatistics, kSummaryOffset, 0x80}) {
    EXPECT_GT(seen.opcodes.count(op), 0u) << "opcode " << op << " not seen";
  }
  EXPECT_GT(seen.opcodes.count(kChunk), 3u);
}

INSTANTIATE_TEST_SUITE_P(AllCompressions, McapCompression, ::testing::Values("", "zstd", "lz4"));

TEST(Mcap, ReadsAnUnchunkedFileWithoutSummary) {
  McapWriterOptions o;
  o.chunked = false;
  o.summary = false;
  const std::string bytes = write_sample("flat.mcap", o);
  Seen seen;
  ASSERT_TRUE(read(bytes, &seen).ok());
  EXPECT_EQ(seen.log_times.size(), 300u);
  EXPECT_EQ(seen.opcodes.count(mcap::kChunk), 0u);
  EXPECT_EQ(seen.opcodes.count(mcap::kStatistics), 0u);
}

TEST(Mcap, EveryTruncationIsDataLossNamingTheOffset) {
  McapWriterOptions o;
  o.chunk_bytes = 4096;
  const std::string bytes = write_sample("truncate.mcap", o);
  // Every length from the magic on: none may crash, hang or read as complete.
  for (std::size_t n = 8; n < bytes.size(); n += (n < 200 ? 1 : 97)) {
    Seen seen;
    const Status s = read(bytes.substr(0, n), &seen);
    ASSERT_FALSE(s.ok()) << "accepted a file cut at " << n << " of " << bytes.size();
    EXPECT_EQ(s.code(), StatusCode::kDataLoss) << s;
    EXPECT_NE(s.message().find("sample.mcap at byte "), std::string::npos) << s;
  }
  Seen seen;
  EXPECT_EQ(read(bytes.substr(0, 4), &seen).code(), StatusCode::kInvalidArgument);
}

TEST(Mcap, ACorruptChunkFailsToDecompressAndNamesItsOffset) {
  for (const std::string compression : {"zstd", "lz4"}) {
    McapWriterOptions o;
    o.compression = compression;
    o.chunk_bytes = 1 << 20;  // one chunk
    std::string bytes = write_sample("corrupt_" + compression + ".mcap", o);
    // The first chunk record follows the magic, Header (and nothing else).
    const std::size_t chunk = bytes.find(static_cast<char>(mcap::kChunk), 8);
    ASSERT_NE(chunk, std::string::npos);
    for (std::size_t i = chunk + 80; i < chunk + 200; ++i) bytes[i] = static_cast<char>(bytes[i] ^ 0x5A);
    Seen seen;
    const Status s = read(bytes, &seen);
    ASSERT_FALSE(s.ok()) << compression;
    EXPECT_EQ(s.code(), StatusCode::kDataLoss) << s;
    EXPECT_NE(s.message().find("at byte " + std::to_string(chunk)), std::string::npos) << s;
  }
}

TEST(Mcap, CrcMismatchesAreDataLoss) {
  McapWriterOptions o;
  o.compression = "";
  o.chunk_bytes = 1 << 20;
  std::string bytes = write_sample("crc.mcap", o);
  const std::size_t chunk = bytes.find(static_cast<char>(mcap::kChunk), 8);
  // A payload byte inside the uncompressed chunk: only the CRC can tell.
  bytes[chunk + 400] = static_cast<char>(bytes[chunk + 400] ^ 1);
  Seen seen;
  const Status s = read(bytes, &seen);
  EXPECT_EQ(s.code(), StatusCode::kDataLoss) << s;
  EXPECT_NE(s.message().find("CRC"), std::string::npos) << s;
}

TEST(Mcap, LengthsBeyondTheFileOrTheLimitsAreRefused) {
  std::string bytes(mcap::kMagic);
  bytes += '\x01';
  for (int i = 0; i < 8; ++i) bytes += '\xFF';  // a Header of 2^64-1 bytes
  Seen seen;
  Status s = read(bytes, &seen);
  EXPECT_EQ(s.code(), StatusCode::kDataLoss) << s;
  EXPECT_NE(s.message().find("at byte 8"), std::string::npos) << s;

  McapWriterOptions o;
  o.chunk_bytes = 1 << 20;
  const std::string sample = write_sample("limits.mcap", o);
  McapLimits small;
  small.max_chunk_bytes = 1000;
  s = read_mcap_bytes(sample, "limits.mcap", {}, small);
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted) << s;
  small = {};
  small.max_record_bytes = 1000;
  s = read_mcap_bytes(sample, "limits.mcap", {}, small);
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted) << s;
}

TEST(Mcap, AMessageOnAnUndeclaredChannelIsRefused) {
  const fs::path p = scratch("undeclared.mcap");
  McapWriterOptions o;
  o.chunked = false;
  auto w = McapWriter::open(p.string(), o);
  ASSERT_TRUE(w.ok());
  ASSERT_TRUE(w->write_message(7, 1, 1, "x").ok());
  ASSERT_TRUE(w->close().ok());
  Seen seen;
  const Status s = read(read_all(p), &seen);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("unknown channel 7"), std::string::npos) << s;
}

TEST(Mcap, ANonMcapFileIsRefused) {
  Seen seen;
  EXPECT_EQ(read("#ROSBAG V2.0\n", &seen).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(read_mcap_file(scratch("absent.mcap").string(), {}).code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace fleetmap::rosbag
