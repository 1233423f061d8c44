// LoamGravityAlignment on a synthetic drive (a circle whose speed swings,
// so there is centripetal and along-track acceleration, IMU off the lidar
// by a lever arm): the accelerometer's up direction is recovered while the
// robot accelerates, an injected roll/pitch error of the odometry is
// levelled away without moving the output, bumps are gated, bad settings
// refused.
#include "repair/loam_gravity_alignment.hpp"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kGravity = 9.80665;
constexpr double kSweepS = 0.1;

// On a circle of radius 12 m, the angle along it phi(t) = w t + c sin(b t):
// speed 1.2 +- 0.5 m/s, lateral acceleration up to ~0.24 m/s^2 and along-
// track up to ~0.25 m/s^2 (1.4 deg each if taken for gravity).
struct CircleDrive {
  double radius_m = 12.0, w = 0.1, c = 0.04, b = 0.5;
  Eigen::Isometry3d T_lidar_imu = Eigen::Isometry3d::Identity();

  CircleDrive() {
    T_lidar_imu.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T_lidar_imu.translation() = Eigen::Vector3d(-0.35, 0.1, -0.75);
  }

  Eigen::Isometry3d T_world_lidar(double t) const {
    const double phi = w * t + c * std::sin(b * t) / b;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(phi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(radius_m * std::sin(phi), radius_m * (1.0 - std::cos(phi)), 1.8);
    return T;
  }

  // Ideal IMU: specific force of the IMU's own point in the IMU frame, plus
  // an optional extra force (a bump).
  std::vector<ImuSample> imu(double t0, double t1, const Eigen::Vector3d& extra = Eigen::Vector3d::Zero()) const {
    std::vector<ImuSample> out;
    constexpr double h = 1e-3;
    auto p = [&](double t) { return T_world_lidar(t) * T_lidar_imu.translation(); };
    // 100 Hz on a fixed grid, so that overlapping calls give equal stamps.
    for (long i = std::lround(std::ceil(t0 * 100.0 - 1e-6)); i <= std::lround(std::floor(t1 * 100.0 + 1e-6)); ++i) {
      const double t = 0.01 * static_cast<double>(i);
      ImuSample s;
      s.stamp_s = t;
      const Eigen::Vector3d a = (p(t + h) - 2.0 * p(t) + p(t - h)) / (h * h);
      const Eigen::Matrix3d R_world_imu = T_world_lidar(t).linear() * T_lidar_imu.linear();
      s.linear_acceleration_mps2 = R_world_imu.transpose() * (a + Eigen::Vector3d(0.0, 0.0, kGravity)) + extra;
      s.angular_velocity_radps = Eigen::Vector3d::Zero();  // not used by the alignment
      out.push_back(s);
    }
    return out;
  }
};

double tilt_between_deg(const Eigen::Matrix3d& R_estimate, const Eigen::Matrix3d& R_truth) {
  // Angle between the up directions each attitude puts in the sensor frame.
  const Eigen::Vector3d a = R_estimate.transpose() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d b = R_truth.transpose() * Eigen::Vector3d::UnitZ();
  return std::atan2(a.cross(b).norm(), a.dot(b)) / kDeg;
}

double yaw_of(const Eigen::Matrix3d& R) { return std::atan2(R(1, 0), R(0, 0)); }

TEST(LoamGravityAlignment, MeasuresUpWhileTheRobotAccelerates) {
  const CircleDrive drive;
  LoamGravityConfig config;
  LoamGravityAlignment alignment(config, drive.T_lidar_imu);
  int measured = 0;
  double worst_deg = 0.0, worst_uncompensated_deg = 0.0;
  for (int k = 0; k < 200; ++k) {
    const double t = kSweepS * k;
    alignment.add_imu(drive.imu(t - 0.12, t + 0.12));  // overlapping, like the odometry's
    const GravityUpdate u = alignment.update(t, drive.T_world_lidar(t));
    if (!u.measurement) continue;
    ++measured;
    const double error = std::acos(std::min(1.0, u.measurement->up_lmap.z())) / kDeg;
    worst_deg = std::max(worst_deg, error);
    // What the window would read without removing the acceleration.
    Eigen::Vector3d f = Eigen::Vector3d::Zero();
    int n = 0;
    for (const ImuSample& s : drive.imu(u.measurement->window_begin_s, u.measurement->window_end_s)) {
      f += drive.T_world_lidar(s.stamp_s).linear() * drive.T_lidar_imu.linear() * s.linear_acceleration_mps2;
      ++n;
    }
    worst_uncompensated_deg = std::max(worst_uncompensated_deg, std::acos((f / n).normalized().z()) / kDeg);
  }
  EXPECT_GT(measured, 180);  // all but the first window and a half
  EXPECT_LT(worst_deg, 0.02) << "the kinematic acceleration was not removed";
  EXPECT_GT(worst_uncompensated_deg, 0.5) << "the drive must accelerate for this test to mean anything";
}

TEST(LoamGravityAlignment, LevelsAnInjectedRollAndPitchErrorWithoutMovingTheOutput) {
  const CircleDrive drive;
  LoamGravityConfig config;
  LoamGravityAlignment alignment(config, drive.T_lidar_imu);
  // The odometry's frame is tilted by 1.2 deg roll and -0.8 deg pitch about
  // a point away from the origin (a drifted local map).
  Eigen::Isometry3d T_lmap_world = Eigen::Isometry3d::Identity();
  T_lmap_world.linear() = (Eigen::AngleAxisd(1.2 * kDeg, Eigen::Vector3d::UnitX()) *
                           Eigen::AngleAxisd(-0.8 * kDeg, Eigen::Vector3d::UnitY()))
                              .toRotationMatrix();
  T_lmap_world.translation() = Eigen::Vector3d(3.0, -2.0, 0.5);
  double initial_tilt_deg = 0.0, max_jump_m = 0.0, max_yaw_change_deg = 0.0;
  Eigen::Isometry3d T_odom_lidar = Eigen::Isometry3d::Identity();
  for (int k = 0; k < 600; ++k) {
    const double t = kSweepS * k;
    const Eigen::Isometry3d T_lmap_lidar = T_lmap_world * drive.T_world_lidar(t);
    const Eigen::Isometry3d before = alignment.T_odom_lmap() * T_lmap_lidar;
    alignment.add_imu(drive.imu(t - 0.12, t + 0.12));
    const GravityUpdate u = alignment.update(t, T_lmap_lidar);
    T_odom_lidar = alignment.T_odom_lmap() * T_lmap_lidar;
    if (k == 0) initial_tilt_deg = tilt_between_deg(T_odom_lidar.linear(), drive.T_world_lidar(t).linear());
    max_jump_m = std::max(max_jump_m, (T_odom_lidar.translation() - before.translation()).norm());
    max_yaw_change_deg =
        std::max(max_yaw_change_deg, std::abs(yaw_of(T_odom_lidar.linear()) - yaw_of(before.linear())) / kDeg);
    if (u.applied) {
      EXPECT_GT(u.robust_weight, 0.0);
    }
  }
  const double final_tilt_deg = tilt_between_deg(T_odom_lidar.linear(), drive.T_world_lidar(59.9).linear());
  EXPECT_GT(initial_tilt_deg, 1.3);
  EXPECT_LT(final_tilt_deg, 0.02) << "from " << initial_tilt_deg << " deg";
  EXPECT_LT(max_jump_m, 1e-9) << "the correction must turn about the sensor";
  EXPECT_LT(max_yaw_change_deg, 0.01) << "levelling must not turn the heading";
}

TEST(LoamGravityAlignment, DropsWindowsWhoseForceIsNotGravity) {
  const CircleDrive drive;
  LoamGravityConfig config;
  LoamGravityAlignment alignment(config, drive.T_lidar_imu);
  // A pothole: 1 m/s^2 more along the IMU's z for the whole run.
  for (int k = 0; k < 40; ++k) {
    const double t = kSweepS * k;
    alignment.add_imu(drive.imu(t - 0.12, t + 0.12, Eigen::Vector3d(0.0, 0.0, 1.0)));
    const GravityUpdate u = alignment.update(t, drive.T_world_lidar(t));
    EXPECT_FALSE(u.measurement.has_value()) << "sweep " << k;
    EXPECT_FALSE(u.applied);
  }
  EXPECT_TRUE(alignment.T_odom_lmap().isApprox(Eigen::Isometry3d::Identity()));
}

TEST(LoamGravityAlignment, NeedsSamplesAcrossTheWholeWindow) {
  const CircleDrive drive;
  LoamGravityAlignment alignment(LoamGravityConfig{}, drive.T_lidar_imu);
  for (int k = 0; k < 30; ++k) {
    const double t = kSweepS * k;
    // No samples between 1.0 s and 1.9 s.
    std::vector<ImuSample> imu;
    for (const ImuSample& s : drive.imu(t - 0.12, t + 0.12)) {
      if (s.stamp_s < 1.0 || s.stamp_s > 1.9) imu.push_back(s);
    }
    alignment.add_imu(imu);
    const GravityUpdate u = alignment.update(t, drive.T_world_lidar(t));
    if (u.measurement) {
      EXPECT_TRUE(u.measurement->window_end_s < 1.0 || u.measurement->window_begin_s > 1.9)
          << "a window over the gap at " << u.measurement->window_begin_s;
    }
  }
}

TEST(LoamGravityAlignment, DisabledDoesNothing) {
  const CircleDrive drive;
  LoamGravityConfig config;
  config.enabled = false;
  LoamGravityAlignment alignment(config, drive.T_lidar_imu);
  Eigen::Isometry3d tilted = Eigen::Isometry3d::Identity();
  tilted.linear() = Eigen::AngleAxisd(2.0 * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (int k = 0; k < 30; ++k) {
    const double t = kSweepS * k;
    alignment.add_imu(drive.imu(t - 0.12, t + 0.12));
    EXPECT_FALSE(alignment.update(t, tilted * drive.T_world_lidar(t)).applied);
  }
  EXPECT_TRUE(alignment.T_odom_lmap().isApprox(Eigen::Isometry3d::Identity()));
}

TEST(LoamGravityAlignment, RefusesBadSettings) {
  EXPECT_TRUE(LoamGravityConfig{}.validate().ok());
  auto with = [](auto change) {
    LoamGravityConfig c;
    change(c);
    return c.validate();
  };
  EXPECT_FALSE(with([](LoamGravityConfig& c) { c.gain = 0.0; }).ok());
  EXPECT_FALSE(with([](LoamGravityConfig& c) { c.gain = 1.0; }).ok());
  EXPECT_FALSE(with([](LoamGravityConfig& c) { c.window_s = 0.0; }).ok());
  EXPECT_FALSE(with([](LoamGravityConfig& c) { c.velocity_span_s = -1.0; }).ok());
  EXPECT_FALSE(with([](LoamGravityConfig& c) { c.std_rad = 0.0; }).ok());
  EXPECT_FALSE(with([](LoamGravityConfig& c) { c.max_force_error_mps2 = std::nan(""); }).ok());
  // Disabled settings are not checked (nothing uses them).
  EXPECT_TRUE(with([](LoamGravityConfig& c) {
                c.enabled = false;
                c.gain = 0.0;
              }).ok());
}

}  // namespace
}  // namespace fleetmap
