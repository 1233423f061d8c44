// The point counts a PLY or PCD header declares are checked against the
// file's size before anything is allocated for them (issue 17, case 5): a
// negative or huge `element vertex` made PCL's reader allocate without bound
// or abort, and an ascii PCD's POINTS was reserved by `fleetmap align`.
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/ply_header.hpp"
#include "mapserver/ply_reader.hpp"
#include "tests/mapserver/io_test_util.hpp"

namespace fleetmap {
namespace {

using testing::ScratchDir;

// A binary little-endian PLY of three float vertices whose header declares `count`.
std::string write_binary_ply(const ScratchDir& dir, const std::string& name, const std::string& count) {
  const std::string header = "ply\nformat binary_little_endian 1.0\ncomment made by a test\nelement vertex " + count +
                             "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  std::vector<std::uint8_t> data;
  for (int i = 0; i < 9; ++i) testing::append_value(data, static_cast<float>(i));
  const std::string path = dir.file(name);
  testing::write_bytes(path, header, data);
  return path;
}

TEST(PointCountLimits, PlyWithAHostileVertexCountIsRefusedNamingTheFile) {
  ScratchDir dir;
  int file_no = 0;
  for (const std::string count :
       {"-5", "-1", "2147483647", "4294967295", "1099511627776", "4", "18446744073709551616", "3e9", ""}) {
    const std::string path = write_binary_ply(dir, "v" + std::to_string(file_no++) + ".ply", count);
    auto stream = open_ply_point_stream(path);
    ASSERT_FALSE(stream.ok()) << "count " << count;
    EXPECT_EQ(stream.status().code(), StatusCode::kInvalidArgument) << stream.status();
    EXPECT_NE(stream.status().message().find(path), std::string::npos) << stream.status();
  }
  // The honest count still reads.
  const std::string good = write_binary_ply(dir, "good.ply", "3");
  auto stream = open_ply_point_stream(good);
  ASSERT_TRUE(stream.ok()) << stream.status();
  auto pts = testing::read_all(**stream);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 3u);
  EXPECT_EQ((*pts)[2].z, 8.0);
}

TEST(PointCountLimits, AsciiPlyCountsNeedTwoBytesPerValue) {
  const std::string body = "1 2 3\n4 5 6\n";
  auto header = parse_ply_header(
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nelement face 0\nproperty list uchar int vertex_indices\n"
      "end_header\n" +
      body);
  ASSERT_TRUE(header.ok()) << header.status();
  ASSERT_EQ(header->elements.size(), 2u);
  EXPECT_EQ(header->elements[0].min_item_bytes, 6u);
  // 4 vertices of at least 6 bytes do not fit in 12 bytes; 2 do.
  EXPECT_EQ(check_ply_counts_fit(*header, header->header_bytes + body.size()).code(), StatusCode::kInvalidArgument);
  header->elements[0].count = 2;
  EXPECT_TRUE(check_ply_counts_fit(*header, header->header_bytes + body.size()).ok());
}

TEST(PointCountLimits, PlyHeadersThatAreNotPlyAreRefused) {
  for (const char* text :
       {"", "ply\n", "plyx\nformat ascii 1.0\nend_header\n", "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n",
        "ply\nformat utf8 1.0\nend_header\n", "ply\nelement vertex 1\nend_header\n",
        "ply\nformat ascii 1.0\nbogus line\nend_header\n"}) {
    EXPECT_EQ(parse_ply_header(text).status().code(), StatusCode::kInvalidArgument) << text;
  }
  std::string long_header = "ply\nformat ascii 1.0\n";
  while (long_header.size() <= kPlyMaxHeaderBytes) long_header += "comment padding padding padding\n";
  EXPECT_EQ(parse_ply_header(long_header + "end_header\n").status().code(), StatusCode::kInvalidArgument);
}

TEST(PointCountLimits, AsciiPcdWithAHugePointCountIsRefusedAtOpen) {
  ScratchDir dir;
  const std::string path = dir.file("huge.pcd");
  testing::write_text(path,
                      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1099511627776\n"
                      "HEIGHT 1\nPOINTS 1099511627776\nDATA ascii\n1 2 3\n");
  auto reader = PcdStreamReader::open(path);
  ASSERT_FALSE(reader.ok());
  // kDataLoss, as for a binary PCD shorter than its header says.
  EXPECT_EQ(reader.status().code(), StatusCode::kDataLoss) << reader.status();
  EXPECT_NE(reader.status().message().find(path), std::string::npos) << reader.status();
}

TEST(PointCountLimits, CompressedPcdWhoseCountOverflowsIsRefused) {
  ScratchDir dir;
  // 2^62 points of 4 bytes: points * row bytes wraps to 0, which matched an
  // empty payload and left the reader pointing past its buffer.
  const std::string path = dir.file("wrap.pcd");
  std::vector<std::uint8_t> data;
  testing::append_value(data, std::uint32_t{0});
  testing::append_value(data, std::uint32_t{0});
  testing::write_bytes(path,
                       "VERSION 0.7\nFIELDS x y z _\nSIZE 1 1 1 1\nTYPE U U U U\nWIDTH 4611686018427387904\n"
                       "HEIGHT 1\nDATA binary_compressed\n",
                       data);
  auto reader = PcdStreamReader::open(path);
  ASSERT_FALSE(reader.ok());
  EXPECT_EQ(reader.status().code(), StatusCode::kInvalidArgument) << reader.status();

  // A size word that claims more than LZF can expand the payload to.
  const std::string lying = dir.file("lying.pcd");
  data.clear();
  testing::append_value(data, std::uint32_t{4});
  testing::append_value(data, std::uint32_t{12000000});
  for (int i = 0; i < 4; ++i) data.push_back(0);
  testing::write_bytes(lying,
                       "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1000000\nHEIGHT 1\n"
                       "DATA binary_compressed\n",
                       data);
  reader = PcdStreamReader::open(lying);
  ASSERT_FALSE(reader.ok());
  EXPECT_EQ(reader.status().code(), StatusCode::kInvalidArgument) << reader.status();
}

}  // namespace
}  // namespace fleetmap
