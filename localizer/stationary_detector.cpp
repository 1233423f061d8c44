#include "localizer/stationary_detector.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

Eigen::Vector3d StationaryDetector::mean_specific_force() const {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& [t, s] : window_) mean += s.specific_force_mps2;
  mean /= static_cast<double>(window_.size());
  return mean;
}

void StationaryDetector::add(double stamp_s, const ImuInBase& imu, std::optional<double> wheel_mps) {
  // A short window of low rotation and steady specific force.
  window_.emplace_back(stamp_s, imu);
  while (!window_.empty() && window_.front().first < stamp_s - bounds_.window_s) window_.pop_front();
  const Eigen::Vector3d mean = mean_specific_force();
  double max_gyro = 0.0;
  for (const auto& [t, s] : window_) max_gyro = std::max(max_gyro, s.angular_velocity_radps.norm());
  double var = 0.0;
  for (const auto& [t, s] : window_) var += (s.specific_force_mps2 - mean).squaredNorm();
  var /= static_cast<double>(window_.size());
  // Constant velocity on a smooth road looks like standing still to an IMU:
  // when the wheels report motion, the robot is not stationary.
  const bool wheels_still = !wheel_mps || std::abs(*wheel_mps) < bounds_.wheel_mps;
  const bool still =
      window_.size() >= 10 && max_gyro < bounds_.gyro_radps && std::sqrt(var) < bounds_.accel_std_mps2 && wheels_still;
  if (!still) {
    still_since_s_ = -1.0;
  } else if (still_since_s_ < 0.0) {
    still_since_s_ = stamp_s;
  }
}

}  // namespace fleetmap
