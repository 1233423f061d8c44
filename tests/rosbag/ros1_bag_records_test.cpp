// The ROS 1 record walk (tools/rosbag/ros1_bag_records.hpp) against bags
// that Debian's rosbag_storage writes (uncompressed, lz4, bz2), then the same
// bags damaged: cut at many points, an unknown op, a header length of 4 GiB,
// a damaged compressed chunk, another format version. Each error is the
// bag's name and a byte offset at or before the damage, and an import of a
// damaged bag leaves nothing behind.
#include "tools/rosbag/ros1_bag_records.hpp"

#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "tests/rosbag/bag_test_files.hpp"
#include "tools/rosbag/ros1_bag.hpp"
#include "tools/rosbag/rosbag_import.hpp"

namespace fleetmap::rosbag {
namespace {

namespace fs = std::filesystem;

fs::path scratch() {
  const fs::path p =
      fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "ros1_records" / ("p" + std::to_string(::getpid()));
  fs::create_directories(p);
  return p;
}

using testing::read_bytes;
using testing::write_bytes;

// 2 s of 100 Hz IMU in chunks of about 4 KiB (so the bag has several).
fs::path write_imu_bag(const std::string& name, ::rosbag::CompressionType compression) {
  const fs::path path = scratch() / name;
  ::rosbag::Bag bag(path.string(), ::rosbag::bagmode::Write);
  bag.setCompression(compression);
  bag.setChunkThreshold(4096);
  for (int i = 0; i < 200; ++i) {
    sensor_msgs::Imu m;
    m.header.stamp.fromNSec(1700000000000000000ull + static_cast<std::uint64_t>(i) * 10000000ull);
    m.header.frame_id = "imu_link";
    m.linear_acceleration.z = 9.81 + 1e-3 * i;
    bag.write("/imu", m.header.stamp, m);
  }
  bag.close();
  return path;
}

// The byte offset an error names ("BAG at byte N: ...").
std::uint64_t offset_in(const Status& s, const fs::path& bag) {
  const std::string key = bag.string() + " at byte ";
  const std::size_t at = s.message().find(key);
  if (at == std::string::npos) return UINT64_MAX;
  return std::stoull(s.message().substr(at + key.size()));
}

std::uint32_t u32_at(const std::string& bytes, std::size_t p) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(bytes[p + static_cast<std::size_t>(i)]);
  return v;
}

// The offsets of the top-level records (u32 header_len, header, u32 data_len, data).
std::vector<std::size_t> record_offsets(const std::string& bytes) {
  std::vector<std::size_t> out;
  for (std::size_t pos = 13; pos + 8 <= bytes.size();) {
    out.push_back(pos);
    const std::size_t header = u32_at(bytes, pos);
    pos += 8 + header + u32_at(bytes, pos + 4 + header);
  }
  return out;
}

class Ros1Records : public ::testing::TestWithParam<int> {};

TEST_P(Ros1Records, TheLibrarysBagsWalkCleanly) {
  const auto compression = static_cast<::rosbag::CompressionType>(GetParam());
  const fs::path bag = write_imu_bag("clean_" + std::to_string(GetParam()) + ".bag", compression);
  Ros1BagCheckOptions deep;
  deep.open_chunks = true;
  const auto check = check_ros1_bag(bag.string(), deep);
  ASSERT_TRUE(check.ok()) << check.status();
  EXPECT_GE(check->chunks, 3u);
  // Inside the chunks: every message, and the connection record once (in
  // the chunk of its first message).
  EXPECT_EQ(check->chunk_records, 201u);
  std::size_t messages = 0;
  BagCallbacks callbacks;
  callbacks.on_message = [&](const BagMessage&) {
    ++messages;
    return Status::Ok();
  };
  ASSERT_TRUE(read_ros1_bag(bag.string(), callbacks).ok());
  EXPECT_EQ(messages, 200u);
}

INSTANTIATE_TEST_SUITE_P(Compressions, Ros1Records,
                         ::testing::Values(static_cast<int>(::rosbag::compression::Uncompressed),
                                           static_cast<int>(::rosbag::compression::LZ4),
                                           static_cast<int>(::rosbag::compression::BZ2)));

TEST(Ros1RecordErrors, ACutAnywhereNamesTheRecordAtOrBeforeIt) {
  const std::string bytes = read_bytes(write_imu_bag("full.bag", ::rosbag::compression::LZ4));
  const fs::path cut = scratch() / "cut.bag";
  for (std::size_t length = 14; length < bytes.size(); length += bytes.size() / 37) {
    write_bytes(cut, bytes.substr(0, length));
    const auto r = read_ros1_bag(cut.string(), {});
    ASSERT_FALSE(r.ok()) << "cut at " << length;
    EXPECT_EQ(r.code(), StatusCode::kDataLoss) << r;
    const std::uint64_t at = offset_in(r, cut);
    EXPECT_LE(at, length) << r;
    EXPECT_NE(r.message().find("truncated"), std::string::npos) << r;
  }
}

TEST(Ros1RecordErrors, AnImportOfACutBagNamesTheOffsetAndLeavesNothing) {
  const std::string bytes = read_bytes(write_imu_bag("import_full.bag", ::rosbag::compression::BZ2));
  const fs::path bag = scratch() / "import_cut.bag";
  write_bytes(bag, bytes.substr(0, bytes.size() / 2));
  const fs::path out = scratch() / "import_cut_out";
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status();
  EXPECT_LE(offset_in(r.status(), bag), bytes.size() / 2) << r.status();
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
}

TEST(Ros1RecordErrors, BadRecordsAreNamedByTheirOffset) {
  const std::string bytes = read_bytes(write_imu_bag("bad_source.bag", ::rosbag::compression::LZ4));
  const std::vector<std::size_t> records = record_offsets(bytes);
  ASSERT_GT(records.size(), 4u);
  const std::size_t chunk = records[1];  // after the bag header
  const fs::path bag = scratch() / "bad.bag";

  // An op no version of the format defines.
  std::string bad_op = bytes;
  const std::size_t op = bad_op.find("op=", chunk);
  ASSERT_LT(op, chunk + 64);
  bad_op[op + 3] = '\x09';
  write_bytes(bag, bad_op);
  Status r = read_ros1_bag(bag.string(), {});
  EXPECT_EQ(r.code(), StatusCode::kDataLoss) << r;
  EXPECT_EQ(offset_in(r, bag), chunk) << r;
  EXPECT_NE(r.message().find("unknown op 0x09"), std::string::npos) << r;

  // A record header length of 4 GiB - 1.
  std::string huge = bytes;
  for (int i = 0; i < 4; ++i) huge[chunk + static_cast<std::size_t>(i)] = '\xff';
  write_bytes(bag, huge);
  r = read_ros1_bag(bag.string(), {});
  EXPECT_EQ(r.code(), StatusCode::kDataLoss) << r;
  EXPECT_EQ(offset_in(r, bag), chunk) << r;

  // The lz4 bytes of the first chunk damaged: the library fails, the walk
  // opens the chunks and names the damaged one.
  std::string damaged = bytes;
  const std::size_t data = chunk + 8 + u32_at(bytes, chunk);
  const std::size_t data_len = u32_at(bytes, data - 4);
  ASSERT_GT(data_len, 64u);
  for (std::size_t i = data + 16; i < data + data_len - 16; ++i) damaged[i] = static_cast<char>(damaged[i] ^ 0x5A);
  write_bytes(bag, damaged);
  Ros1BagCheckOptions deep;
  deep.open_chunks = true;
  const auto checked = check_ros1_bag(bag.string(), deep);
  ASSERT_FALSE(checked.ok());
  EXPECT_EQ(checked.status().code(), StatusCode::kDataLoss) << checked.status();
  EXPECT_EQ(offset_in(checked.status(), bag), chunk) << checked.status();
  EXPECT_NE(checked.status().message().find("chunk fails to decompress (lz4)"), std::string::npos) << checked.status();
  r = read_ros1_bag(bag.string(), {});
  EXPECT_EQ(r.code(), StatusCode::kDataLoss) << r;
  EXPECT_EQ(offset_in(r, bag), chunk) << r;
}

TEST(Ros1RecordErrors, OtherFilesAreNotRos1Bags) {
  const fs::path bag = scratch() / "other.bag";
  write_bytes(bag, "#ROSBAG V1.2\nxxxxxxxxxxxxxxxxxxxxxxxx");
  auto r = check_ros1_bag(bag.string());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status();
  EXPECT_NE(r.status().message().find("format 1.2"), std::string::npos) << r.status();
  write_bytes(bag, "PK\x03\x04 a zip file");
  r = check_ros1_bag(bag.string());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status();
  EXPECT_EQ(check_ros1_bag((scratch() / "missing.bag").string()).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace fleetmap::rosbag
