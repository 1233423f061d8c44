#include "repair/loam_settings_from_lidar.hpp"

#include <algorithm>

#include "repair/loam_odometry.hpp"

namespace fleetmap {

void apply_lidar_description(const LidarDescription& lidar, LoamOdometryConfig& config) {
  if (lidar.sweep_period_s > 0.0) config.sweep_duration_s = lidar.sweep_period_s;
  config.features.min_range_m = std::max(config.features.min_range_m, lidar.min_range_m);
  config.features.max_range_m = std::min(config.features.max_range_m, lidar.max_range_m);
  if (lidar.range_noise_std_m > 0.0) config.features.range_noise_m = lidar.range_noise_std_m;
}

}  // namespace fleetmap
