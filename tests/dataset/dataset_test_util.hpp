// Helpers for the dataset tests: scratch directories under the build tree
// and a small synthetic dataset with known contents.
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "tools/dataset/dataset_writer.hpp"

namespace fleetmap::dataset::testing {

// A fresh, empty directory for one test.
inline std::string scratch_dir(const std::string& name) {
  const std::filesystem::path p = std::filesystem::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "dataset" / name;
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

inline DatasetMetadata small_metadata() {
  DatasetMetadata m;
  m.description = "synthetic test dataset";
  m.origin = {39.79, 116.50, 30.0};
  m.duration_s = 2.0;
  m.lidar = make_16_beam_ring_model();
  m.lidar_to_base.translation_m = Eigen::Vector3d(0.25, 0.0, 1.05);
  m.imu_to_base.translation_m = Eigen::Vector3d(-0.1, 0.05, 0.3);
  m.noise["imu"]["gyro_noise_density_radps_sqrthz"] = 1.7e-4;
  m.scenario.simulated = true;
  m.scenario.seed = 0xFFFFFFFFFFFFFFFFull;  // exercises exact 64-bit seeds
  m.scenario.world_seed = 7;
  return m;
}

// A sweep like a 16-beam lidar's: every ring, azimuth in firing order,
// ranges 1..90 m, time offsets across 100 ms.
inline LidarScan synthetic_scan(double stamp_s, std::uint32_t seed, int columns = 360) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> range(1.0, 90.0), intensity(0.0, 255.0);
  LidarScan scan;
  scan.stamp_s = stamp_s;
  const double kDeg = 3.14159265358979323846 / 180.0;
  for (int c = 0; c < columns; ++c) {
    const double az = 2.0 * 3.14159265358979323846 * c / columns;
    for (int ring = 0; ring < 16; ++ring) {
      if ((rng() % 10) == 0) continue;  // missing return
      const double el = (-15.0 + 2.0 * ring) * kDeg;
      const double r = range(rng);
      LidarPoint p;
      p.x_m = static_cast<float>(r * std::cos(el) * std::cos(az));
      p.y_m = static_cast<float>(r * std::cos(el) * std::sin(az));
      p.z_m = static_cast<float>(r * std::sin(el));
      p.intensity = static_cast<float>(std::round(intensity(rng)));
      p.ring = static_cast<std::uint16_t>(ring);
      p.time_offset_s = static_cast<float>(0.1 * c / columns);
      scan.points.push_back(p);
    }
  }
  return scan;
}

struct SyntheticCounts {
  std::size_t imu = 0, gnss = 0, wheel = 0, truth = 0, scans = 0;
};

// 2 s of every sensor at its nominal rate, deterministic.
inline SyntheticCounts write_synthetic_dataset(const std::string& dir, const DatasetWriterOptions& options = {}) {
  auto w = DatasetWriter::create(dir, small_metadata(), options);
  EXPECT_TRUE(w.ok()) << w.status();
  SyntheticCounts n;
  for (int k = 0; k <= 200; ++k, ++n.imu) {
    ImuSample s;
    s.stamp_s = k * 0.01;
    s.angular_velocity_radps = Eigen::Vector3d(0.001 * k, -0.002, 0.1 * std::sin(k * 0.05));
    s.linear_acceleration_mps2 = Eigen::Vector3d(0.1, 0.0, 9.80665 + 0.001 * k);
    EXPECT_TRUE(w->add(s).ok());
  }
  for (int k = 0; k <= 10; ++k, ++n.gnss) {
    GnssFix f;
    f.stamp_s = k * 0.2;
    f.lat_deg = 39.79 + 1e-6 * k;
    f.lon_deg = 116.50 - 2e-6 * k;
    f.alt_m = 30.5;
    f.heading_rad = 0.3 + 0.01 * k;
    f.position_std_m = 0.25;
    f.heading_std_rad = 0.015;
    EXPECT_TRUE(w->add(f).ok());
  }
  for (int k = 0; k <= 100; ++k, ++n.wheel) EXPECT_TRUE(w->add(WheelSpeed{k * 0.02, 1.5 + 0.001 * k}).ok());
  for (int k = 0; k <= 200; ++k, ++n.truth) {
    PoseStamped p;
    p.stamp_s = k * 0.01;
    p.position_m = Eigen::Vector3d(0.015 * k, 2.0, 0.01);
    p.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3 + 0.001 * k, Eigen::Vector3d::UnitZ()));
    EXPECT_TRUE(w->add_ground_truth(p).ok());
  }
  for (int k = 0; k < 20; ++k, ++n.scans) EXPECT_TRUE(w->add(synthetic_scan(k * 0.1, 100 + k)).ok());
  EXPECT_TRUE(w->write_truth_regions("{\"corruptions\": [], \"changes\": []}\n").ok());
  EXPECT_TRUE(w->finish().ok());
  return n;
}

}  // namespace fleetmap::dataset::testing
