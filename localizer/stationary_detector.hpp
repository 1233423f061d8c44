// StationaryDetector: tells from the IMU (and the wheels, when they report)
// whether the robot stands still, for zero-velocity updates and the `imu`
// method's GNSS updates at rest. Still: over the last window_s, gyro norm
// and accelerometer spread below their bounds and the wheels (if any) below
// wheel_mps, for at least min_s.
#pragma once

#include <Eigen/Core>
#include <deque>
#include <optional>
#include <utility>

#include "localizer/imu_frame.hpp"

namespace fleetmap {

// The Localizer fills these from LocalizerSettings::stationary_*.
struct StationaryBounds {
  double window_s = 0.0;
  double gyro_radps = 0.0;
  double accel_std_mps2 = 0.0;
  double wheel_mps = 0.0;
  double min_s = 0.0;
};

class StationaryDetector {
 public:
  explicit StationaryDetector(const StationaryBounds& bounds) : bounds_(bounds) {}

  // One accepted IMU sample (base frame) and the latest wheel speed.
  void add(double stamp_s, const ImuInBase& imu, std::optional<double> wheel_mps);
  // Still since at least min_s before `stamp_s`.
  bool stationary_at(double stamp_s) const {
    return still_since_s_ >= 0.0 && stamp_s - still_since_s_ >= bounds_.min_s;
  }
  bool empty() const { return window_.empty(); }
  // Mean specific force over the window (not empty): gravity when still.
  Eigen::Vector3d mean_specific_force() const;

 private:
  StationaryBounds bounds_;
  std::deque<std::pair<double, ImuInBase>> window_;
  double still_since_s_ = -1.0;
};

}  // namespace fleetmap
