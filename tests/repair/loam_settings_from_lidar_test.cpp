// The shared LOAM feeding (repair/loam_settings_from_lidar.hpp): the `loam`
// localizer and the repair engine must configure LOAM identically from a
// sensor description.
#include "repair/loam_settings_from_lidar.hpp"

#include <gtest/gtest.h>

#include "repair/loam_odometry.hpp"

namespace fleetmap {
namespace {

TEST(LoamSettingsFromLidar, NarrowsRangesTakesNoiseAndPeriod) {
  LoamOdometryConfig c;
  const double default_min = c.features.min_range_m;
  LidarDescription d;
  d.sweep_period_s = 0.05;
  d.min_range_m = default_min + 1.5;  // narrower than the default: taken
  d.max_range_m = 60.0;
  d.range_noise_std_m = 0.035;
  apply_lidar_description(d, c);
  EXPECT_DOUBLE_EQ(c.sweep_duration_s, 0.05);
  EXPECT_DOUBLE_EQ(c.features.min_range_m, default_min + 1.5);
  EXPECT_DOUBLE_EQ(c.features.max_range_m, 60.0);
  EXPECT_DOUBLE_EQ(c.features.range_noise_m, 0.035);
  EXPECT_TRUE(c.validate().ok());
}

TEST(LoamSettingsFromLidar, NeverWidensDefaultsAndKeepsUnknownNoise) {
  LoamOdometryConfig c;
  const LoamOdometryConfig defaults;
  LidarDescription d;  // min 0, max infinite, noise unknown
  d.sweep_period_s = 0.0;  // unknown: default stays
  apply_lidar_description(d, c);
  EXPECT_DOUBLE_EQ(c.features.min_range_m, defaults.features.min_range_m);
  EXPECT_DOUBLE_EQ(c.features.max_range_m, defaults.features.max_range_m);
  EXPECT_DOUBLE_EQ(c.features.range_noise_m, defaults.features.range_noise_m);
  EXPECT_DOUBLE_EQ(c.sweep_duration_s, defaults.sweep_duration_s);
}

}  // namespace
}  // namespace fleetmap
