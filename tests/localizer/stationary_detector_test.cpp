// StationaryDetector: still only after min_s of a quiet IMU window, not
// while turning or while the wheels report motion, and the window's mean
// specific force is gravity at rest.
#include "localizer/stationary_detector.hpp"

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

StationaryBounds bounds() {
  StationaryBounds b;
  b.window_s = 0.5;
  b.gyro_radps = 0.02;
  b.accel_std_mps2 = 0.05;
  b.wheel_mps = 0.05;
  b.min_s = 1.0;
  return b;
}

ImuInBase at_rest() {
  ImuInBase imu;
  imu.angular_velocity_radps = Eigen::Vector3d(0.001, -0.002, 0.003);
  imu.specific_force_mps2 = Eigen::Vector3d(0.0, 0.0, 9.81);
  return imu;
}

TEST(StationaryDetector, StillOnlyAfterTheMinimumTimeOfAQuietWindow) {
  StationaryDetector d(bounds());
  EXPECT_TRUE(d.empty());
  double t = 0.0;
  for (; t < 0.5; t += 0.01) d.add(t, at_rest(), std::nullopt);
  // Quiet since the 10th sample (t = 0.09): not yet min_s of it.
  EXPECT_FALSE(d.stationary_at(t));
  for (; t < 1.5; t += 0.01) d.add(t, at_rest(), std::nullopt);
  EXPECT_TRUE(d.stationary_at(t));
  EXPECT_NEAR(d.mean_specific_force().z(), 9.81, 1e-12);
}

TEST(StationaryDetector, NotStillWhileTurningOrWhileTheWheelsMove) {
  StationaryDetector turning(bounds());
  ImuInBase turn = at_rest();
  turn.angular_velocity_radps.z() = 0.1;
  for (double t = 0.0; t < 2.0; t += 0.01) turning.add(t, turn, std::nullopt);
  EXPECT_FALSE(turning.stationary_at(2.0));

  // Constant speed on a smooth road looks like rest to the IMU alone.
  StationaryDetector rolling(bounds());
  for (double t = 0.0; t < 2.0; t += 0.01) rolling.add(t, at_rest(), 1.2);
  EXPECT_FALSE(rolling.stationary_at(2.0));

  // One turning sample ends a still period.
  StationaryDetector d(bounds());
  double t = 0.0;
  for (; t < 2.0; t += 0.01) d.add(t, at_rest(), 0.0);
  EXPECT_TRUE(d.stationary_at(t));
  d.add(t, turn, 0.0);
  EXPECT_FALSE(d.stationary_at(t + 0.01));
}

}  // namespace
}  // namespace fleetmap
