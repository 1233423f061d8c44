// The streaming PCD reader on files written here by hand: every data format,
// field orders and types, and the malformed files it must refuse clearly.
#include "mapserver/pcd_stream_reader.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "io_test_util.hpp"
#include "mapserver/lzf.hpp"
#include "mapserver/pcd_writer.hpp"

namespace fleetmap {
namespace {

using testing::append_value;
using testing::read_all;
using testing::ScratchDir;
using testing::write_bytes;
using testing::write_text;

TEST(PcdStreamReader, AsciiWithAnyFieldOrderAndExtraFields) {
  ScratchDir dir;
  const std::string path = dir.file("a.pcd");
  write_text(path,
             "# made by hand\n"
             "VERSION 0.7\nFIELDS intensity normal z _ y x\nSIZE 4 4 8 1 4 8\nTYPE U F F U I F\n"
             "COUNT 1 3 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n"
             "7 0 0 1 1.5 0 -2 500000.125\n"
             "\n"
             "8 0 0 1 -1.25 0 3 4321987.5\r\n"
             "9 1 1 1 nan 0 4 1e3\n");
  auto reader = PcdStreamReader::open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_TRUE((*reader)->info().has_intensity);
  EXPECT_TRUE((*reader)->info().double_xyz == false);  // y is I4
  auto pts = read_all(**reader, 2);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 3u);
  EXPECT_DOUBLE_EQ((*pts)[0].x, 500000.125);
  EXPECT_DOUBLE_EQ((*pts)[0].y, -2.0);
  EXPECT_DOUBLE_EQ((*pts)[0].z, 1.5);
  EXPECT_FLOAT_EQ((*pts)[0].intensity, 7.0f);
  EXPECT_DOUBLE_EQ((*pts)[1].x, 4321987.5);
  EXPECT_DOUBLE_EQ((*pts)[1].z, -1.25);
  EXPECT_TRUE(std::isnan((*pts)[2].z));  // passed through; the importer decides
  EXPECT_DOUBLE_EQ((*pts)[2].x, 1000.0);
}

// A binary file with double x/y (UTM-like), int16 z and uint8 intensity.
std::string mixed_binary_header(int points) {
  return "VERSION 0.7\nFIELDS rgb x y z intensity\nSIZE 4 8 8 2 1\nTYPE U F F I U\nCOUNT 1 1 1 1 1\n"
         "WIDTH " + std::to_string(points) + "\nHEIGHT 1\nPOINTS " + std::to_string(points) + "\nDATA binary\n";
}
std::vector<std::uint8_t> mixed_binary_rows(int points) {
  std::vector<std::uint8_t> data;
  for (int i = 0; i < points; ++i) {
    append_value<std::uint32_t>(data, 0xffffffu);
    append_value<double>(data, 690000.0 + i * 0.001);
    append_value<double>(data, 5334000.0 - i * 0.002);
    append_value<std::int16_t>(data, static_cast<std::int16_t>(-i));
    append_value<std::uint8_t>(data, static_cast<std::uint8_t>(i % 256));
  }
  return data;
}

TEST(PcdStreamReader, BinaryMixedTypesStreamThroughATinyBuffer) {
  ScratchDir dir;
  const std::string path = dir.file("b.pcd");
  const int n = 1000;
  write_bytes(path, mixed_binary_header(n), mixed_binary_rows(n));
  PcdStreamReader::Settings small;
  small.buffer_bytes = 64;  // 2 rows at a time: many refills
  auto reader = PcdStreamReader::open(path, small);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_TRUE((*reader)->info().double_xyz);
  EXPECT_EQ((*reader)->info().declared_points, 1000u);
  auto pts = read_all(**reader, 7);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 1000u);
  for (int i = 0; i < n; ++i) {
    ASSERT_DOUBLE_EQ((*pts)[i].x, 690000.0 + i * 0.001);
    ASSERT_DOUBLE_EQ((*pts)[i].y, 5334000.0 - i * 0.002);
    ASSERT_DOUBLE_EQ((*pts)[i].z, -i);
    ASSERT_FLOAT_EQ((*pts)[i].intensity, static_cast<float>(i % 256));
  }
  EXPECT_EQ((*reader)->bytes_consumed(), std::filesystem::file_size(path));
}

TEST(PcdStreamReader, EmptyCloudReadsNothing) {
  ScratchDir dir;
  const std::string path = dir.file("e.pcd");
  write_text(path, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA binary\n");
  auto reader = PcdStreamReader::open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  auto pts = read_all(**reader);
  ASSERT_TRUE(pts.ok());
  EXPECT_TRUE(pts->empty());
}

// ---- malformed files -------------------------------------------------------

struct BadFile {
  const char* name;
  std::string header;
  std::vector<std::uint8_t> data;
  StatusCode code;
  const char* message_part;
};

std::vector<std::uint8_t> float_rows(int points, int floats_per_row) {
  std::vector<std::uint8_t> d;
  for (int i = 0; i < points * floats_per_row; ++i) append_value<float>(d, 0.5f * static_cast<float>(i));
  return d;
}

std::vector<std::uint8_t> without_last_bytes(std::vector<std::uint8_t> v, std::size_t n) {
  v.resize(v.size() - n);
  return v;
}

const std::string kXyzHeader4 = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 1\nPOINTS 4\n";

class PcdStreamReaderRefuses : public ::testing::TestWithParam<BadFile> {};

TEST_P(PcdStreamReaderRefuses, WithAClearError) {
  ScratchDir dir;
  const BadFile& bad = GetParam();
  const std::string path = dir.file("bad.pcd");
  write_bytes(path, bad.header, bad.data);
  auto reader = PcdStreamReader::open(path);
  Status status;
  if (!reader.ok()) {
    status = reader.status();
  } else {
    auto pts = read_all(**reader);
    ASSERT_FALSE(pts.ok()) << bad.name << ": read " << pts->size() << " points without an error";
    status = pts.status();
  }
  EXPECT_EQ(status.code(), bad.code) << bad.name << ": " << status;
  EXPECT_NE(status.message().find(bad.message_part), std::string::npos) << bad.name << ": " << status;
}

INSTANTIATE_TEST_SUITE_P(
    MalformedFiles, PcdStreamReaderRefuses,
    ::testing::Values(
        BadFile{"missing_z", "FIELDS x y intensity\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4\nPOINTS 4\nDATA binary\n",
                float_rows(4, 3), StatusCode::kInvalidArgument, "no 'z' field"},
        BadFile{"not_a_keyword", "# .PCD\nVERSION 0.7\nFELDS x y z\nDATA binary\n", {},
                StatusCode::kInvalidArgument, "not a PCD header keyword: 'FELDS'"},
        BadFile{"garbage", "\x89PNG\r\n\x1a\n", float_rows(100, 3), StatusCode::kInvalidArgument, "PCD header"},
        BadFile{"no_data_line", kXyzHeader4, {}, StatusCode::kInvalidArgument, "ends before its DATA line"},
        BadFile{"points_lie", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4\nHEIGHT 1\nPOINTS 5\nDATA binary\n",
                float_rows(5, 3), StatusCode::kInvalidArgument, "is not WIDTH * HEIGHT"},
        BadFile{"size_type_mismatch", "FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 4\nDATA binary\n",
                float_rows(4, 3), StatusCode::kInvalidArgument, "SIZE 3"},
        BadFile{"field_count_mismatch", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F\nWIDTH 4\nDATA binary\n",
                float_rows(4, 3), StatusCode::kInvalidArgument, "same number of entries"},
        BadFile{"unknown_data", kXyzHeader4 + "DATA binary_zipped\n", float_rows(4, 3),
                StatusCode::kInvalidArgument, "unknown DATA format"},
        BadFile{"negative_width", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH -4\nDATA binary\n", {},
                StatusCode::kInvalidArgument, "not a count"},
        BadFile{"x_count_3", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 3 1 1\nWIDTH 4\nDATA binary\n",
                float_rows(4, 5), StatusCode::kInvalidArgument, "COUNT 3"},
        BadFile{"binary_truncated", kXyzHeader4 + "DATA binary\n",
                without_last_bytes(float_rows(4, 3), 5),
                StatusCode::kDataLoss, "truncated binary PCD"},
        BadFile{"binary_trailing_bytes", kXyzHeader4 + "DATA binary\n", float_rows(5, 3),
                StatusCode::kInvalidArgument, "bytes after the 4 points"},
        BadFile{"ascii_truncated", kXyzHeader4 + "DATA ascii\n",
                std::vector<std::uint8_t>{'1', ' ', '2', ' ', '3', '\n'}, StatusCode::kDataLoss,
                "truncated ascii PCD"},
        BadFile{"ascii_short_row", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n",
                std::vector<std::uint8_t>{'1', ' ', '2', '\n'}, StatusCode::kInvalidArgument, "has 2 values"},
        BadFile{"ascii_not_a_number", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n",
                std::vector<std::uint8_t>{'1', ' ', 'x', ' ', '3', '\n'}, StatusCode::kInvalidArgument,
                "not a number"},
        BadFile{"ascii_extra_rows", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n",
                std::vector<std::uint8_t>{'1', ' ', '2', ' ', '3', '\n', '4', ' ', '5', ' ', '6', '\n'},
                StatusCode::kInvalidArgument, "data after the 1 points"},
        BadFile{"compressed_no_sizes", kXyzHeader4 + "DATA binary_compressed\n", {1, 2},
                StatusCode::kDataLoss, "no payload size words"},
        BadFile{"compressed_wrong_raw_size", kXyzHeader4 + "DATA binary_compressed\n",
                {4, 0, 0, 0, 47, 0, 0, 0, 0, 0, 0, 0}, StatusCode::kInvalidArgument, "need 48"},
        BadFile{"compressed_payload_truncated", kXyzHeader4 + "DATA binary_compressed\n",
                {100, 0, 0, 0, 48, 0, 0, 0, 0, 0, 0, 0}, StatusCode::kDataLoss, "payload of 100 bytes"},
        // A literal run of 32 bytes claimed, 3 present.
        BadFile{"compressed_corrupt_lzf", kXyzHeader4 + "DATA binary_compressed\n",
                {4, 0, 0, 0, 48, 0, 0, 0, 31, 1, 2, 3}, StatusCode::kDataLoss, "LZF"}),
    [](const ::testing::TestParamInfo<BadFile>& param_info) { return std::string(param_info.param.name); });

TEST(PcdStreamReader, MissingFileIsNotFound) {
  auto reader = PcdStreamReader::open("/nonexistent/dir/map.pcd");
  ASSERT_FALSE(reader.ok());
  EXPECT_EQ(reader.status().code(), StatusCode::kNotFound);
}

// ---- LZF -------------------------------------------------------------------

TEST(Lzf, LiteralsAndOverlappingBackReferences) {
  // "abc" literal, then a back reference of length 7 at distance 3: "abcabcabca".
  const std::uint8_t in[] = {2, 'a', 'b', 'c', (5 << 5) | 0, 2};
  std::uint8_t out[10];
  ASSERT_TRUE(lzf_decompress(in, sizeof in, out, sizeof out).ok());
  EXPECT_EQ(std::string(reinterpret_cast<char*>(out), 10), "abcabcabca");
}

TEST(Lzf, LongBackReferenceUsesTheExtraLengthByte) {
  // 'z', then length 7 + 10 + 2 = 19 at distance 1: twenty 'z's.
  const std::uint8_t in[] = {0, 'z', (7 << 5) | 0, 10, 0};
  std::uint8_t out[20];
  ASSERT_TRUE(lzf_decompress(in, sizeof in, out, sizeof out).ok());
  EXPECT_EQ(std::string(reinterpret_cast<char*>(out), 20), std::string(20, 'z'));
}

TEST(Lzf, RefusesReferencesOutsideTheOutput) {
  std::uint8_t out[16];
  const std::uint8_t before_start[] = {0, 'a', (1 << 5) | 0, 5};  // distance 6 > 1 byte produced
  EXPECT_EQ(lzf_decompress(before_start, sizeof before_start, out, sizeof out).code(), StatusCode::kDataLoss);
  const std::uint8_t too_long[] = {0, 'a', (7 << 5) | 0, 200, 0};  // 209 bytes into 16
  EXPECT_EQ(lzf_decompress(too_long, sizeof too_long, out, sizeof out).code(), StatusCode::kDataLoss);
  const std::uint8_t short_output[] = {1, 'a', 'b'};  // 2 bytes, 16 expected
  EXPECT_EQ(lzf_decompress(short_output, sizeof short_output, out, sizeof out).code(), StatusCode::kDataLoss);
  const std::uint8_t cut[] = {(2 << 5) | 0};  // reference without its distance byte
  EXPECT_EQ(lzf_decompress(cut, sizeof cut, out, sizeof out).code(), StatusCode::kDataLoss);
}

// PcdWriter's generalisations (used by the dataset's scans and the HTTP tile
// download): extra per-point fields, the in-memory sink, refused settings.
PcdWriterSettings scan_like_settings() {
  PcdWriterSettings ws;
  ws.extra_fields = {{"ring", 'U', 2}, {"time", 'F', 4}, {"label", 'I', 1}};
  ws.comments = {"scan"};
  return ws;
}

TEST(PcdWriter, ExtraFieldsAreTypedAndReadBack) {
  ScratchDir dir;
  const std::string path = dir.file("scan.pcd");
  const std::vector<SourcePoint> pts = {{1.5, -2.0, 3.25, 7.0f}, {4.0, 5.0, 6.0, 0.5f}};
  // ring, time, label per point; 70000 clamps to U2's max, -3.7 truncates to -3.
  const std::vector<double> extra = {3, 0.0125, -3.7, 70000, 0.05, 200};
  auto w = PcdWriter::create(path, scan_like_settings());
  ASSERT_TRUE(w.ok()) << w.status();
  ASSERT_TRUE((*w)->write(pts.data(), extra.data(), pts.size()).ok());
  ASSERT_TRUE((*w)->finish().ok());

  auto reader = PcdStreamReader::open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  const PcdHeader& h = (*reader)->header();
  ASSERT_EQ(h.fields.size(), 7u);
  EXPECT_EQ(h.fields[4].name, "ring");
  EXPECT_EQ(h.fields[4].type, 'U');
  EXPECT_EQ(h.fields[4].size, 2u);
  EXPECT_EQ(h.fields[6].type, 'I');
  EXPECT_EQ(h.row_bytes, 16u + 2u + 4u + 1u);
  auto got = read_all(**reader);
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_EQ(got->size(), 2u);
  EXPECT_DOUBLE_EQ((*got)[0].x, 1.5);
  EXPECT_FLOAT_EQ((*got)[1].intensity, 0.5f);

  const std::string bytes = testing::read_bytes(path);
  const auto* row = reinterpret_cast<const std::uint8_t*>(bytes.data() + h.data_offset);
  EXPECT_EQ(decode_pcd_value(row + h.fields[4].offset, 'U', 2), 3.0);
  EXPECT_EQ(decode_pcd_value(row + h.fields[5].offset, 'F', 4), static_cast<double>(0.0125f));
  EXPECT_EQ(decode_pcd_value(row + h.fields[6].offset, 'I', 1), -3.0);
  row += h.row_bytes;
  EXPECT_EQ(decode_pcd_value(row + h.fields[4].offset, 'U', 2), 65535.0);
  EXPECT_EQ(decode_pcd_value(row + h.fields[6].offset, 'I', 1), 127.0);
}

TEST(PcdWriter, InMemorySinkWritesTheSameBytesAsAFile) {
  ScratchDir dir;
  const std::string path = dir.file("m.pcd");
  std::vector<SourcePoint> pts;
  for (int i = 0; i < 5000; ++i) pts.push_back({0.5 * i, -0.25 * i, 1.0, static_cast<float>(i % 256)});
  PcdWriterSettings ws;
  ws.buffer_bytes = 1000;  // many flushes
  ws.viewpoint = "40 -20 0 1 0 0 0";
  auto file = PcdWriter::create(path, ws);
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_TRUE((*file)->write(pts.data(), pts.size()).ok());
  ASSERT_TRUE((*file)->finish().ok());
  auto memory = PcdWriter::create_in_memory(ws);
  ASSERT_TRUE(memory.ok()) << memory.status();
  EXPECT_TRUE((*memory)->release_bytes().empty());  // nothing before finish()
  ASSERT_TRUE((*memory)->write(pts.data(), 1234).ok());
  ASSERT_TRUE((*memory)->write(pts.data() + 1234, pts.size() - 1234).ok());
  ASSERT_TRUE((*memory)->finish().ok());
  const std::string bytes = (*memory)->release_bytes();
  // Same bytes except that the in-memory header has the exact counts, unpadded.
  std::string file_bytes = testing::read_bytes(path);
  const std::string padded = "5000" + std::string(16, ' ') + "\n";
  for (const char* key : {"WIDTH ", "POINTS "}) {
    const std::size_t at = file_bytes.find(std::string(key) + padded);
    ASSERT_NE(at, std::string::npos) << key;
    file_bytes.replace(at, std::string(key).size() + padded.size(), std::string(key) + "5000\n");
  }
  EXPECT_EQ(bytes, file_bytes);
  EXPECT_EQ((*memory)->bytes_written(), bytes.size());
  EXPECT_NE(bytes.find("VIEWPOINT 40 -20 0 1 0 0 0\n"), std::string::npos);
  EXPECT_NE(bytes.find("POINTS 5000\nDATA binary\n"), std::string::npos);
}

TEST(PcdWriter, RefusesBadSettingsAndMissingExtraValues) {
  auto with_field = [](PcdExtraField f) {
    PcdWriterSettings ws;
    ws.extra_fields = {std::move(f)};
    return ws;
  };
  PcdWriterSettings newline;
  newline.comments = {"two\nlines"};
  const std::vector<PcdWriterSettings> refused = {
      with_field({"ring", 'X', 2}),       // unknown type
      with_field({"time", 'F', 2}),       // no F2
      with_field({"intensity", 'F', 4}),  // already written
      with_field({"a b", 'F', 4}),        // would split the FIELDS line
      newline};
  for (const PcdWriterSettings& ws : refused) {
    EXPECT_EQ(PcdWriter::create_in_memory(ws).status().code(), StatusCode::kInvalidArgument);
  }

  auto w = PcdWriter::create_in_memory(scan_like_settings());
  ASSERT_TRUE(w.ok()) << w.status();
  const SourcePoint p{};
  EXPECT_EQ((*w)->write(&p, 1).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ((*w)->write(&p, nullptr, 1).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE((*w)->finish().ok());
  EXPECT_EQ((*w)->finish().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace fleetmap
