// Bad datasets give clear errors naming the file (and line), never a crash.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "tests/dataset/dataset_test_util.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/sensor_csv.hpp"

namespace fleetmap::dataset {
namespace {

using testing::scratch_dir;
using testing::write_synthetic_dataset;

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  in.seekg(0, std::ios::end);
  std::string s(static_cast<std::size_t>(in.tellg()), '\0');
  in.seekg(0);
  in.read(s.data(), static_cast<std::streamsize>(s.size()));
  return s;
}

void write_all(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

// Replaces line `line_no` (1-based) of a text file.
void replace_line(const std::string& path, int line_no, const std::string& text) {
  std::ifstream in(path);
  std::string out, line;
  for (int n = 1; std::getline(in, line); ++n) out += (n == line_no ? text : line) + "\n";
  in.close();
  write_all(path, out);
}

void expect_error(const std::string& dir, StatusCode code, const std::string& needle) {
  auto r = DatasetReader::open(dir);
  ASSERT_FALSE(r.ok()) << "expected an error containing '" << needle << "'";
  EXPECT_EQ(r.status().code(), code) << r.status();
  EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status();
}

TEST(DatasetErrors, MissingDirectoryAndFiles) {
  expect_error(scratch_dir("none") + "/absent", StatusCode::kNotFound, "absent");
  const std::string dir = scratch_dir("missing");
  write_synthetic_dataset(dir);
  std::filesystem::remove(dir + "/metadata.json");
  expect_error(dir, StatusCode::kNotFound, "metadata.json");
  write_synthetic_dataset(dir, {{}, true});
  std::filesystem::remove(dir + "/scans.idx");
  expect_error(dir, StatusCode::kNotFound, "scans.idx");
}

TEST(DatasetErrors, TruncatedScansFile) {
  const std::string dir = scratch_dir("truncated");
  write_synthetic_dataset(dir);
  const std::string bin = dir + "/scans.bin";
  std::filesystem::resize_file(bin, std::filesystem::file_size(bin) - 100);
  expect_error(dir, StatusCode::kDataLoss, "scans.bin: truncated");
  std::filesystem::resize_file(bin, 20);
  expect_error(dir, StatusCode::kDataLoss, "scans.bin");
}

TEST(DatasetErrors, TruncatedIndexAndTrailingBytes) {
  const std::string dir = scratch_dir("index");
  write_synthetic_dataset(dir);
  const std::string idx = dir + "/scans.idx";
  std::filesystem::resize_file(idx, std::filesystem::file_size(idx) - 5);
  expect_error(dir, StatusCode::kDataLoss, "scans.idx");
  write_synthetic_dataset(dir, {{}, true});
  std::ofstream(dir + "/scans.bin", std::ios::app | std::ios::binary) << "garbage";
  expect_error(dir, StatusCode::kDataLoss, "after the last indexed scan");
}

TEST(DatasetErrors, CorruptScanIsReportedWhenRead) {
  const std::string dir = scratch_dir("bitflip");
  write_synthetic_dataset(dir);
  auto reader0 = DatasetReader::open(dir);
  ASSERT_TRUE(reader0.ok());
  const auto entry = reader0->scans().index()[5];
  std::string bytes = read_all(dir + "/scans.bin");
  bytes[entry.offset + entry.bytes / 2] ^= 0x40;
  write_all(dir + "/scans.bin", bytes);
  auto reader = DatasetReader::open(dir);
  ASSERT_TRUE(reader.ok()) << reader.status();  // the index is intact
  EXPECT_TRUE(reader->scans().read(4).ok());
  auto bad = reader->scans().read(5);
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(bad.status().message().find("scans.bin"), std::string::npos) << bad.status();
  // The stream surfaces the same error instead of skipping the scan.
  auto stream = reader->stream();
  SensorMessage msg;
  Status failure;
  while (true) {
    auto more = stream->next(&msg);
    if (!more.ok()) {
      failure = more.status();
      break;
    }
    if (!*more) break;
  }
  EXPECT_EQ(failure.code(), StatusCode::kDataLoss);
}

TEST(DatasetErrors, BadCsvLinesNameFileAndLine) {
  const std::string dir = scratch_dir("csv");
  write_synthetic_dataset(dir);
  replace_line(dir + "/imu.csv", 5, "0.03,1,2,three,4,5,6");
  expect_error(dir, StatusCode::kInvalidArgument, "imu.csv:5:");

  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/wheel.csv", 7, "0.1,1.5,9");
  expect_error(dir, StatusCode::kInvalidArgument, "wheel.csv:7: expected 2 fields");

  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/gnss.csv", 4, "0.1,nan,116.5,30,0.3,1,0.25,0.015");
  expect_error(dir, StatusCode::kInvalidArgument, "gnss.csv:4:");

  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/imu.csv", 10, "0.01,0,0,0,0,0,9.8");  // stamp goes back in time
  expect_error(dir, StatusCode::kInvalidArgument, "imu.csv:10: stamp");

  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/ground_truth.csv", 1, "t,x,y,z,qx,qy,qz,qw");
  expect_error(dir, StatusCode::kInvalidArgument, "ground_truth.csv:1: header");

  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/ground_truth.csv", 3, "0.01,0,0,0,0,0,0,2");
  expect_error(dir, StatusCode::kInvalidArgument, "ground_truth.csv:3: quaternion");
}

TEST(DatasetErrors, BadMetadata) {
  const std::string dir = scratch_dir("metadata");
  write_synthetic_dataset(dir);
  write_all(dir + "/metadata.json", "{ not json");
  expect_error(dir, StatusCode::kInvalidArgument, "metadata.json: not valid JSON");
  write_synthetic_dataset(dir, {{}, true});
  std::string meta = read_all(dir + "/metadata.json");
  meta.replace(meta.find("\"imu\": 100.0"), 12, "\"imu\": -1.0");
  write_all(dir + "/metadata.json", meta);
  expect_error(dir, StatusCode::kInvalidArgument, "rate of imu");
  write_synthetic_dataset(dir, {{}, true});
  meta = read_all(dir + "/metadata.json");
  meta.replace(meta.find("\"origin\""), 8, "\"origon\"");
  write_all(dir + "/metadata.json", meta);
  expect_error(dir, StatusCode::kInvalidArgument, "'origin': missing");
}

// The GNSS lever arm is optional (absent: the antenna at base), read back
// exactly, and refused when it is not three finite numbers within 20 m.
TEST(DatasetErrors, GnssLeverArmIsOptionalAndBounded) {
  DatasetMetadata m = testing::small_metadata();
  EXPECT_EQ(metadata_to_json(m).find("gnss_antenna_in_base_m"), std::string::npos);
  m.gnss_antenna_in_base_m = Eigen::Vector3d(0.1, -0.35, 1.9);
  const std::string text = metadata_to_json(m);
  auto back = metadata_from_json(text, "meta.json");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->gnss_antenna_in_base_m, m.gnss_antenna_in_base_m);
  const std::size_t key = text.find("\"gnss_antenna_in_base_m\"");
  ASSERT_NE(key, std::string::npos);
  const std::size_t open = text.find('[', key), close = text.find(']', key);
  auto with_value = [&](const std::string& value) {
    return metadata_from_json(text.substr(0, open) + value + text.substr(close + 1), "meta.json");
  };
  auto two = with_value("[0.1, 0.2]");
  ASSERT_FALSE(two.ok());
  EXPECT_NE(two.status().message().find("extrinsics.gnss_antenna_in_base_m"), std::string::npos) << two.status();
  auto far = with_value("[0, 0, 25]");
  ASSERT_FALSE(far.ok());
  EXPECT_NE(far.status().message().find("within 20 m"), std::string::npos) << far.status();
  EXPECT_FALSE(with_value("[0, \"up\", 1]").ok());
}

// Issue 17: values that parse but mean something else are refused.
TEST(DatasetErrors, HeadingInDegreesAndHeadingValidOtherThanZeroOrOne) {
  const std::string dir = scratch_dir("heading");
  write_synthetic_dataset(dir);
  replace_line(dir + "/gnss.csv", 4, "0.4,39.79,116.5,30.5,171.9,1,0.25,0.015");
  expect_error(dir, StatusCode::kInvalidArgument, "gnss.csv:4: heading_rad");
  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/gnss.csv", 4, "0.4,39.79,116.5,30.5,0.3,2,0.25,0.015");
  expect_error(dir, StatusCode::kInvalidArgument, "gnss.csv:4: heading_valid");
  // Both usual wrappings of a heading in radians are taken, and an invalid
  // heading's value is not judged.
  write_synthetic_dataset(dir, {{}, true});
  replace_line(dir + "/gnss.csv", 4, "0.4,39.79,116.5,30.5,-3.1,1,0.25,0.015");
  replace_line(dir + "/gnss.csv", 5, "0.6,39.79,116.5,30.5,6.2,1,0.25,0.015");
  replace_line(dir + "/gnss.csv", 6, "0.8,39.79,116.5,30.5,400,0,0.25,0.015");
  auto reader = DatasetReader::open(dir);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_FALSE(reader->gnss()[4].heading_valid);
}

TEST(DatasetErrors, FrameOtherThanEnuIsRefused) {
  const std::string dir = scratch_dir("frame");
  write_synthetic_dataset(dir);
  std::string meta = read_all(dir + "/metadata.json");
  meta.replace(meta.find("\"enu\""), 5, "\"ned\"");
  write_all(dir + "/metadata.json", meta);
  expect_error(dir, StatusCode::kInvalidArgument, "frame");
}

TEST(DatasetErrors, TruthCsvsAreValidatedWhenPresent) {
  const std::string dir = scratch_dir("truth_csv");
  write_synthetic_dataset(dir);
  const std::string bias_header =
      "stamp_s,gyro_bias_x_radps,gyro_bias_y_radps,gyro_bias_z_radps,acc_bias_x_mps2,acc_bias_y_mps2,acc_bias_z_mps2\n";
  write_all(dir + "/truth/imu_bias.csv", bias_header + "0.0,0,0,0,0,0,0\n0.01,0,0,0,0,0,0\n");
  const std::string error_header =
      "stamp_s,error_east_m,error_north_m,error_up_m,heading_error_rad,multipath,near_tall_building\n";
  write_all(dir + "/truth/gnss_error.csv", error_header + "0.0,0.1,0.2,0.3,0.01,0,1\n");
  ASSERT_TRUE(DatasetReader::open(dir).ok());
  write_all(dir + "/truth/imu_bias.csv", bias_header + "0.0,0,0,0,0,0,0\n0.0,0,0,0,0,0,0\n");
  expect_error(dir, StatusCode::kInvalidArgument, "imu_bias.csv:3: stamp");
  write_all(dir + "/truth/imu_bias.csv", bias_header);
  write_all(dir + "/truth/gnss_error.csv", error_header + "0.0,0.1,0.2,0.3,0.01,3,1\n");
  expect_error(dir, StatusCode::kInvalidArgument, "gnss_error.csv:2: multipath");
  write_all(dir + "/truth/gnss_error.csv", "t,e,n,u\n");
  expect_error(dir, StatusCode::kInvalidArgument, "gnss_error.csv:1: header");
}

TEST(DatasetErrors, WriterRefusesToOverwriteAndUnorderedStamps) {
  const std::string dir = scratch_dir("writer");
  write_synthetic_dataset(dir);
  auto again = DatasetWriter::create(dir, testing::small_metadata());
  EXPECT_EQ(again.status().code(), StatusCode::kAlreadyExists);
  auto w = DatasetWriter::create(scratch_dir("writer2"), testing::small_metadata());
  ASSERT_TRUE(w.ok());
  EXPECT_TRUE(w->add(WheelSpeed{1.0, 0.0}).ok());
  EXPECT_EQ(w->add(WheelSpeed{0.5, 0.0}).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(w->add(testing::synthetic_scan(1.0, 1)).ok());
  EXPECT_EQ(w->add(testing::synthetic_scan(0.9, 1)).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap::dataset
