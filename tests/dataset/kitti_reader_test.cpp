// KITTI .bin reader: hand-made files with known contents, bad files, and the
// real 64-beam scans in tests/data/kitti_format_scans (skipped when absent).
#include "tools/dataset/kitti_reader.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <vector>

#include <gtest/gtest.h>

#include "tests/dataset/dataset_test_util.hpp"
#include "tools/dataset/scan_codec.hpp"

namespace fleetmap::dataset {
namespace {

void write_floats(const std::string& path, const std::vector<float>& v, std::size_t extra_bytes = 0) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(float)));
  for (std::size_t i = 0; i < extra_bytes; ++i) out.put('\0');
}

TEST(KittiReader, HandMadeScanGetsRingsTimesAndIntensity) {
  const std::string dir = testing::scratch_dir("kitti");
  const LidarRingModel rings = hdl64e_ring_model();
  ASSERT_EQ(rings.ring_count(), 64);
  // Three points on known beams: the top laser (+2 deg), the bottom (-24.33 deg)
  // and the first lower-block laser (-8.83 deg), at azimuths 0, -90, 180 deg.
  std::vector<float> v;
  auto add = [&](double el_deg, double az_deg, double r, float refl) {
    const double el = el_deg * M_PI / 180.0, az = az_deg * M_PI / 180.0;
    v.insert(v.end(), {static_cast<float>(r * std::cos(el) * std::cos(az)),
                       static_cast<float>(r * std::cos(el) * std::sin(az)), static_cast<float>(r * std::sin(el)), refl});
  };
  add(2.0, 0.0, 10.0, 0.5f);
  add(-24.33, -90.0, 5.0, 1.0f);
  add(-8.83, 180.0, 20.0, 0.0f);
  v.insert(v.end(), {0.0f, 0.0f, 0.0f, 0.0f});  // "no return" row
  write_floats(dir + "/000000.bin", v);
  KittiScanOptions options;
  options.stamp_s = 3.5;
  auto scan = read_kitti_bin(dir + "/000000.bin", options);
  ASSERT_TRUE(scan.ok()) << scan.status();
  ASSERT_EQ(scan->points.size(), 3u);
  EXPECT_EQ(scan->stamp_s, 3.5);
  EXPECT_EQ(scan->points[0].ring, 63);
  EXPECT_EQ(scan->points[1].ring, 0);
  EXPECT_EQ(scan->points[2].ring, 31);
  EXPECT_FLOAT_EQ(scan->points[0].intensity, 127.5f);
  EXPECT_FLOAT_EQ(scan->points[0].time_offset_s, 0.0f);
  EXPECT_NEAR(scan->points[1].time_offset_s, 0.025, 1e-6);  // a quarter turn clockwise
  EXPECT_NEAR(scan->points[2].time_offset_s, 0.05, 1e-6);
}

TEST(KittiReader, BadFilesGiveClearErrors) {
  const std::string dir = testing::scratch_dir("kitti_bad");
  EXPECT_EQ(read_kitti_bin(dir + "/missing.bin").status().code(), StatusCode::kNotFound);
  write_floats(dir + "/short.bin", {1, 2, 3, 0.5f, 4, 5}, 0);
  auto s = read_kitti_bin(dir + "/short.bin");
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find("short.bin"), std::string::npos) << s.status();
  write_floats(dir + "/nan.bin", {1, 2, 3, 0.5f, 4, std::nanf(""), 6, 0.1f});
  s = read_kitti_bin(dir + "/nan.bin");
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("point 1"), std::string::npos) << s.status();
}

TEST(KittiReader, FileOverTheSizeLimitIsRefusedBeforeItIsRead) {
  const std::string dir = testing::scratch_dir("kitti_big");
  write_floats(dir + "/big.bin", std::vector<float>(4 * 100, 1.0f));
  KittiScanOptions options;
  options.max_file_bytes = 1000;  // 100 points are 1600 bytes
  auto s = read_kitti_bin(dir + "/big.bin", options);
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("big.bin"), std::string::npos) << s.status();
  options.max_file_bytes = 1600;
  EXPECT_TRUE(read_kitti_bin(dir + "/big.bin", options).ok());
}

TEST(KittiReader, RealHdl64ScansHaveSixtyFourPlausibleRings) {
  const std::filesystem::path dir = std::filesystem::path(FLEETMAP_SHARED_DATA_DIR) / "kitti_format_scans";
  if (!std::filesystem::exists(dir / "000000.bin")) GTEST_SKIP() << "no real KITTI scans at " << dir;
  for (const char* name : {"000000.bin", "000001.bin", "000002.bin"}) {
    auto scan = read_kitti_bin((dir / name).string());
    ASSERT_TRUE(scan.ok()) << scan.status();
    EXPECT_GT(scan->points.size(), 100000u) << name;
    std::vector<std::size_t> per_ring(64, 0);
    double max_time = 0.0;
    for (const LidarPoint& p : scan->points) {
      ++per_ring[p.ring];
      max_time = std::max(max_time, static_cast<double>(p.time_offset_s));
      ASSERT_GE(p.intensity, 0.0f);
      ASSERT_LE(p.intensity, 255.0f);
    }
    std::size_t populated = 0;
    for (std::size_t n : per_ring) populated += n > 300;
    EXPECT_GE(populated, 56u) << name << ": the HDL-64 ring model should explain most beams";
    EXPECT_LT(max_time, 0.1);
    EXPECT_GT(max_time, 0.09);  // a full turn
    // The scans can be stored in scans.bin. The HDL-64's lasers sit off the
    // sensor origin, so near points stray up to a few degrees from their
    // nominal elevation: such data needs a coarser elevation step than the
    // simulator's 0.005 deg (0.05 deg: +-6.35 deg, 2.2 cm at 50 m).
    ScanQuantization wide = ScanQuantization::for_sensor(120.0, hdl64e_ring_model().elevations_deg);
    wide.elevation_step_deg = 0.05;
    auto record = encode_scan_record(*scan, 0, wide, {});
    EXPECT_TRUE(record.ok()) << record.status();
  }
}

}  // namespace
}  // namespace fleetmap::dataset
