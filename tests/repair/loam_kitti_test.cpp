// LOAM on three real consecutive KITTI-format HDL-64E scans (no ring ids,
// no per-point time): rings from elevation, features, and odometry that
// finds the ~0.7 m forward motion between frames. Skipped without the data.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "repair/loam_odometry.hpp"

namespace fleetmap {
namespace {

const std::string kScanDir = std::string(FLEETMAP_SHARED_DATA_DIR) + "/kitti_format_scans/";

// KITTI velodyne .bin: N x 4 float32 (x, y, z, reflectance).
bool read_kitti_bin(const std::string& path, LidarScan& scan) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  float v[4];
  while (in.read(reinterpret_cast<char*>(v), sizeof(v))) {
    LidarPoint p;
    p.x_m = v[0];
    p.y_m = v[1];
    p.z_m = v[2];
    p.intensity = v[3];
    scan.points.push_back(p);
  }
  return !scan.points.empty();
}

// The HDL-64E datasheet layout: an upper block of 32 lasers from +2 deg down
// at 1/3 deg steps, a lower block of 32 from -8.83 deg at 1/2 deg steps.
RingModel hdl64e_model(double azimuth_resolution_deg) {
  std::vector<double> elevations;
  for (int i = 31; i >= 0; --i) elevations.push_back(-8.83 - 0.5 * i);
  for (int i = 31; i >= 0; --i) elevations.push_back(2.0 - i / 3.0);
  auto model = RingModel::create(elevations, azimuth_resolution_deg);
  EXPECT_TRUE(model.ok()) << model.status();
  return *model;
}

class LoamKittiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (int i = 0; i < 3; ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "%06d.bin", i);
      LidarScan scan;
      if (!read_kitti_bin(kScanDir + name, scan)) GTEST_SKIP() << "KITTI scans not found in " << kScanDir;
      scan.stamp_s = 0.1 * i;
      scans_.push_back(std::move(scan));
    }
    const RingModel coarse = hdl64e_model(0.2);
    for (auto& scan : scans_) {
      const std::size_t removed = coarse.assign_rings(scan);
      EXPECT_LT(removed, scan.points.size() / 20) << "most points fit the HDL-64E fan";
    }
    auto azimuth = RingModel::estimate_azimuth_resolution_deg(scans_[0]);
    ASSERT_TRUE(azimuth.ok());
    azimuth_resolution_deg_ = *azimuth;
    model_ = hdl64e_model(azimuth_resolution_deg_);
  }

  std::vector<LidarScan> scans_;
  double azimuth_resolution_deg_ = 0.0;
  RingModel model_;
};

TEST_F(LoamKittiTest, ExtractsSaneFeatureCounts) {
  EXPECT_GT(azimuth_resolution_deg_, 0.05);
  EXPECT_LT(azimuth_resolution_deg_, 0.4);
  auto extractor = LoamFeatureExtractor::create(model_, LoamFeatureConfig{});
  ASSERT_TRUE(extractor.ok());
  LoamFeatures f;
  ASSERT_TRUE(extractor->extract(scans_[0], f).ok());
  std::printf("KITTI 000000: az %.3f deg, sharp %zu less_sharp %zu flat %zu less_flat %zu\n", azimuth_resolution_deg_,
              f.sharp.size(), f.less_sharp.size(), f.flat.size(), f.less_flat.size());
  EXPECT_GT(f.sharp.size(), 200u);
  EXPECT_LE(f.sharp.size(), 64u * 6u * 2u);
  EXPECT_GT(f.flat.size(), 1000u);
  EXPECT_GT(f.less_flat.size(), 5000u);
  EXPECT_LT(f.less_flat.size(), scans_[0].points.size() / 2);
}

TEST_F(LoamKittiTest, OdometryFindsForwardMotion) {
  LoamOdometryConfig config;
  config.deskew = false;  // KITTI's .bin carries no point times
  config.features.range_noise_m = 0.02;
  auto odometry = LoamOdometry::create(model_, config);
  ASSERT_TRUE(odometry.ok());
  Eigen::Isometry3d previous = Eigen::Isometry3d::Identity();
  for (std::size_t i = 0; i < scans_.size(); ++i) {
    auto result = odometry->process(scans_[i]);
    ASSERT_TRUE(result.ok()) << result.status();
    if (i == 0) continue;
    const Eigen::Isometry3d step = previous.inverse() * result->T_odom_lidar;
    const double angle_deg = Eigen::AngleAxisd(step.linear()).angle() * 180.0 / 3.14159265358979;
    std::printf("KITTI %zu->%zu: t = (%.3f, %.3f, %.3f) m, rotation %.3f deg, s2s %d s2m %d, %.1f ms\n", i - 1, i,
                step.translation().x(), step.translation().y(), step.translation().z(), angle_deg,
                result->scan_to_scan_correspondences, result->scan_to_map_correspondences, result->total_ms);
    EXPECT_GT(step.translation().x(), 0.5);
    EXPECT_LT(step.translation().x(), 0.95);
    EXPECT_LT(std::abs(step.translation().y()), 0.1);
    EXPECT_LT(std::abs(step.translation().z()), 0.1);
    EXPECT_LT(angle_deg, 1.0);
    previous = result->T_odom_lidar;
  }
}

}  // namespace
}  // namespace fleetmap
