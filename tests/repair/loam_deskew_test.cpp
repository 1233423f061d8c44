// De-skew: a sweep taken while moving and turning, re-projected to its
// start with the true motion (from the gyro, or constant velocity), must
// land on the true points; without de-skew it is off by the sweep's motion.
#include "repair/loam_deskew.hpp"

#include <gtest/gtest.h>

#include "tests/repair/synthetic_lidar_scene.hpp"

namespace fleetmap {
namespace {

struct Errors {
  double raw_m = 0.0;
  double deskewed_m = 0.0;
};

Errors mean_errors(const SweepMotion& motion, const LidarScan& scan, const std::vector<Eigen::Vector3d>& truth_world,
                   const Eigen::Isometry3d& T_world_start) {
  Errors e;
  LidarScan deskewed = scan;
  deskew_scan(motion, deskewed);
  for (std::size_t i = 0; i < scan.points.size(); ++i) {
    const Eigen::Vector3d truth = T_world_start.inverse() * truth_world[i];
    const LidarPoint& r = scan.points[i];
    const LidarPoint& d = deskewed.points[i];
    e.raw_m += (Eigen::Vector3d(r.x_m, r.y_m, r.z_m) - truth).norm();
    e.deskewed_m += (Eigen::Vector3d(d.x_m, d.y_m, d.z_m) - truth).norm();
    EXPECT_EQ(d.time_offset_s, 0.0f);
  }
  e.raw_m /= static_cast<double>(scan.points.size());
  e.deskewed_m /= static_cast<double>(scan.points.size());
  return e;
}

class DeskewTest : public ::testing::Test {
 protected:
  // 3 m/s and up to 57 deg/s of yaw: a fast turn, 0.3 m and ~5 deg per sweep.
  testing::PlanarTrajectory trajectory{3.0, 1.0, 2.0, 2.0};
  testing::SpinningLidar lidar = [] {
    testing::SpinningLidar l = testing::SpinningLidar::uniform16();
    l.range_noise_m = 0.0;
    return l;
  }();
  double stamp = 0.5;
  std::vector<Eigen::Vector3d> truth;
  LidarScan scan = testing::simulate_sweep(
      testing::make_street_scene(), lidar, [this](double t) { return trajectory.T_world_lidar(t); }, stamp, 1u, &truth);
  Eigen::Isometry3d T_world_start = trajectory.T_world_lidar(stamp);
  Eigen::Isometry3d T_start_end = T_world_start.inverse() * trajectory.T_world_lidar(stamp + 0.1);
};

TEST_F(DeskewTest, ImuRotationAndVelocityRemoveTheSkew) {
  SweepMotion motion;
  const Eigen::Vector3d velocity = T_start_end.translation() / 0.1;
  ASSERT_TRUE(motion.set_from_imu(trajectory.imu(stamp - 0.02, stamp + 0.12, 200.0), stamp, 0.1,
                                  Eigen::Matrix3d::Identity(), velocity)
                  .ok());
  // The integrated rotation over the sweep matches the truth.
  EXPECT_LT(Eigen::AngleAxisd(motion.T_start_end().linear().transpose() * T_start_end.linear()).angle(), 1e-3);
  const Errors e = mean_errors(motion, scan, truth, T_world_start);
  EXPECT_GT(e.raw_m, 0.3);
  EXPECT_LT(e.deskewed_m, 0.03) << "raw " << e.raw_m;
  EXPECT_LT(e.deskewed_m * 10.0, e.raw_m);
}

TEST_F(DeskewTest, ConstantVelocityRemovesTheSkew) {
  SweepMotion motion;
  ASSERT_TRUE(motion.set_constant_velocity(T_start_end, 0.1).ok());
  const Errors e = mean_errors(motion, scan, truth, T_world_start);
  EXPECT_LT(e.deskewed_m * 5.0, e.raw_m) << "raw " << e.raw_m << " deskewed " << e.deskewed_m;
}

TEST_F(DeskewTest, IdentityChangesNothing) {
  SweepMotion motion;
  motion.set_identity();
  const Errors e = mean_errors(motion, scan, truth, T_world_start);
  EXPECT_NEAR(e.raw_m, e.deskewed_m, 1e-9);
}

TEST(IntegrateGyroTest, MatchesClosedFormAndRefusesGaps) {
  std::vector<ImuSample> imu;
  for (int i = 0; i <= 100; ++i) {
    ImuSample s;
    s.stamp_s = 0.01 * i;
    s.angular_velocity_radps = Eigen::Vector3d(0.0, 0.0, 0.5);
    imu.push_back(s);
  }
  // The IMU mounted upside down about x: yaw rate becomes -yaw in the lidar frame.
  const Eigen::Matrix3d R_lidar_imu = Eigen::AngleAxisd(testing::kPi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  auto R = integrate_gyro(imu, 0.1, 0.5, R_lidar_imu);
  ASSERT_TRUE(R.ok());
  EXPECT_NEAR(testing::yaw_of(*R), -0.2, 1e-9);
  EXPECT_EQ(integrate_gyro(imu, 2.0, 3.0, R_lidar_imu).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(integrate_gyro(imu, 0.5, 0.1, R_lidar_imu).status().code(), StatusCode::kInvalidArgument);
  SweepMotion motion;
  EXPECT_EQ(motion.set_from_imu({}, 0.0, 0.1, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(motion.set_constant_velocity(Eigen::Isometry3d::Identity(), 0.0).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
