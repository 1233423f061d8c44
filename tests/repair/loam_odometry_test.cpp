// LOAM odometry on a ray-cast street (ground, boxes, poles) with a lidar
// moving at 1.5 m/s through turns: the recovered trajectory must match the
// truth within 1 % of the distance and 0.5 deg of yaw.
#include "repair/loam_odometry.hpp"

#include <cmath>
#include <algorithm>
#include <cstdio>

#include <gtest/gtest.h>

#include "tests/repair/synthetic_lidar_scene.hpp"

namespace fleetmap {
namespace {

using testing::kDeg;

struct RunErrors {
  double distance_m = 0.0;
  double final_translation_error_m = 0.0;
  double max_translation_error_m = 0.0;
  double max_yaw_error_deg = 0.0;
  double max_rotation_error_deg = 0.0;
  double max_so3_deviation = 0.0;  // || R^T R - I || of the reported poses
  int failed_scans = 0;
  bool degenerate_seen = false;
};

RunErrors run_synthetic(const LoamOdometryConfig& config, int scans, bool pass_imu, double yaw_rate_amplitude,
                        double yaw_period_s = 3.0, bool verbose = false) {
  const testing::Scene scene = testing::make_street_scene();
  const testing::SpinningLidar lidar = testing::SpinningLidar::uniform16();
  const double duration = 0.1 * scans + 0.2;
  const testing::PlanarTrajectory trajectory(1.5, yaw_rate_amplitude, yaw_period_s, duration);
  auto model = RingModel::uniform(16, -15.0, 15.0, 0.2);
  EXPECT_TRUE(model.ok());
  auto odometry = LoamOdometry::create(*model, config);
  EXPECT_TRUE(odometry.ok()) << odometry.status();
  RunErrors errors;
  const Eigen::Isometry3d T_w_l0 = trajectory.T_world_lidar(0.0);
  Eigen::Vector3d last_position = Eigen::Vector3d::Zero();
  for (int k = 0; k < scans; ++k) {
    const double stamp = 0.1 * k;
    const LidarScan scan = testing::simulate_sweep(
        scene, lidar, [&](double t) { return trajectory.T_world_lidar(t); }, stamp, 100u + static_cast<unsigned>(k));
    const std::vector<ImuSample> imu = pass_imu ? trajectory.imu(stamp - 0.11, stamp + 0.11, 200.0) : std::vector<ImuSample>{};
    auto result = odometry->process(scan, imu);
    if (!result.ok()) {
      ++errors.failed_scans;
      ADD_FAILURE() << "scan " << k << ": " << result.status();
      continue;
    }
    const Eigen::Isometry3d T_truth = T_w_l0.inverse() * trajectory.T_world_lidar(stamp);
    const Eigen::Isometry3d T_err = T_truth.inverse() * result->T_odom_lidar;
    const double e_t = T_err.translation().norm();
    const double e_yaw = std::abs(testing::yaw_of(T_err.linear())) / kDeg;
    const double e_rot = Eigen::AngleAxisd(T_err.linear()).angle() / kDeg;
    errors.distance_m += (T_truth.translation() - last_position).norm();
    last_position = T_truth.translation();
    errors.final_translation_error_m = e_t;
    errors.max_translation_error_m = std::max(errors.max_translation_error_m, e_t);
    errors.max_yaw_error_deg = std::max(errors.max_yaw_error_deg, e_yaw);
    errors.max_rotation_error_deg = std::max(errors.max_rotation_error_deg, e_rot);
    errors.degenerate_seen = errors.degenerate_seen || result->degenerate();
    const Eigen::Matrix3d R = result->T_odom_lidar.linear();
    errors.max_so3_deviation =
        std::max(errors.max_so3_deviation, (R.transpose() * R - Eigen::Matrix3d::Identity()).norm());
    if (verbose) {
      std::printf("k=%2d s2s=%4d/%d s2m=%5d/%d feat=%zu/%zu/%zu/%zu eig=%.2e et=%.4f eyaw=%.3f ms=%.1f/%.1f/%.1f\n", k,
                  result->scan_to_scan_correspondences, result->scan_to_scan_iterations,
                  result->scan_to_map_correspondences, result->scan_to_map_iterations, result->sharp,
                  result->less_sharp, result->flat, result->less_flat, result->min_eigenvalue, e_t, e_yaw,
                  result->features_ms, result->scan_to_scan_ms, result->scan_to_map_ms);
    }
  }
  std::printf("synthetic run: %d sweeps, %.2f m, max translation error %.4f m (%.2f %%), final %.4f m, max yaw error %.3f deg, "
              "max rotation error %.3f deg\n",
              scans, errors.distance_m, errors.max_translation_error_m,
              100.0 * errors.max_translation_error_m / std::max(errors.distance_m, 1e-9), errors.final_translation_error_m,
              errors.max_yaw_error_deg, errors.max_rotation_error_deg);
  return errors;
}

// 30 sweeps at 1.5 m/s with yaw rates up to 20 deg/s, no IMU: constant
// velocity prediction and de-skew only.
TEST(LoamOdometryTest, RecoversTurningTrajectoryWithinOnePercent) {
  const RunErrors e = run_synthetic(LoamOdometryConfig{}, 30, /*pass_imu=*/false, 0.35);
  EXPECT_EQ(e.failed_scans, 0);
  EXPECT_GT(e.distance_m, 4.0);
  EXPECT_LT(e.max_translation_error_m, 0.01 * e.distance_m) << "distance " << e.distance_m;
  EXPECT_LT(e.max_yaw_error_deg, 0.5);
  EXPECT_LT(e.max_rotation_error_deg, 0.5);
  EXPECT_FALSE(e.degenerate_seen);
}

// The same with gyro samples: rotation prediction and de-skew from the IMU.
TEST(LoamOdometryTest, RecoversTurningTrajectoryWithImu) {
  const RunErrors e = run_synthetic(LoamOdometryConfig{}, 30, /*pass_imu=*/true, 0.35);
  EXPECT_EQ(e.failed_scans, 0);
  // The pose is chained every sweep; off SO(3) its rounding doubled every
  // sweep (2^30 * 1e-16 here) and became a yaw drift after ~45 sweeps.
  EXPECT_LT(e.max_so3_deviation, 1e-12);
  EXPECT_LT(e.max_translation_error_m, 0.01 * e.distance_m) << "distance " << e.distance_m;
  EXPECT_LT(e.max_yaw_error_deg, 0.5);
  EXPECT_LT(e.max_rotation_error_deg, 0.5);
}

// Sharp turns (up to 46 deg/s): without de-skew every sweep is smeared by
// up to 4.6 deg and the trajectory degrades; with it the error stays small.
TEST(LoamOdometryTest, DeskewReducesErrorInFastTurns) {
  LoamOdometryConfig with;
  LoamOdometryConfig without;
  without.deskew = false;
  const RunErrors e_with = run_synthetic(with, 20, /*pass_imu=*/true, 0.8, 2.0);
  const RunErrors e_without = run_synthetic(without, 20, /*pass_imu=*/true, 0.8, 2.0);
  EXPECT_LT(e_with.max_yaw_error_deg, 0.5);
  EXPECT_LT(e_with.max_translation_error_m, 0.02 * e_with.distance_m);
  EXPECT_LT(e_with.max_yaw_error_deg * 2.0, e_without.max_yaw_error_deg)
      << "with " << e_with.max_yaw_error_deg << " deg, without " << e_without.max_yaw_error_deg << " deg";
}

// A corridor (ground and two long parallel walls) does not constrain motion
// along its axis: the degeneracy indicator must say so.
TEST(LoamOdometryTest, FlagsCorridorAsDegenerate) {
  testing::Scene corridor;
  corridor.boxes = {{0.0, 5.0, 200.0, 0.5, 6.0, 0.0}, {0.0, -5.0, 200.0, 0.5, 6.0, 0.0}};
  const testing::SpinningLidar lidar = testing::SpinningLidar::uniform16();
  const testing::PlanarTrajectory trajectory(1.5, 0.0, 0.0, 1.0);
  auto odometry = LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), LoamOdometryConfig{});
  ASSERT_TRUE(odometry.ok());
  int degenerate = 0;
  for (int k = 0; k < 6; ++k) {
    const LidarScan scan = testing::simulate_sweep(
        corridor, lidar, [&](double t) { return trajectory.T_world_lidar(t); }, 0.1 * k, 7u + static_cast<unsigned>(k));
    auto result = odometry->process(scan);
    ASSERT_TRUE(result.ok()) << result.status();
    // From the third sweep on, scan-to-map decides (the second bootstraps).
    if (k >= 2 && result->degenerate()) ++degenerate;
  }
  EXPECT_EQ(degenerate, 4);
}

TEST(LoamOdometryTest, RefusesBadInput) {
  auto odometry = LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), LoamOdometryConfig{});
  ASSERT_TRUE(odometry.ok());
  LidarScan empty;
  EXPECT_EQ(odometry->process(empty).status().code(), StatusCode::kFailedPrecondition);

  LidarScan wrong_ring;
  LidarPoint p;
  p.x_m = 5.0f;
  p.ring = 16;
  wrong_ring.points.push_back(p);
  EXPECT_EQ(odometry->process(wrong_ring).status().code(), StatusCode::kInvalidArgument);

  const testing::Scene scene = testing::make_street_scene();
  const testing::PlanarTrajectory still(0.0, 0.0, 0.0, 1.0);
  const LidarScan scan = testing::simulate_sweep(scene, testing::SpinningLidar::uniform16(),
                                                 [&](double t) { return still.T_world_lidar(t); }, 1.0, 1u);
  ASSERT_TRUE(odometry->process(scan).ok());
  EXPECT_EQ(odometry->process(scan).status().code(), StatusCode::kInvalidArgument);  // same stamp again

  LoamOdometryConfig bad;
  bad.sweep_duration_s = 0.0;
  EXPECT_EQ(LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), bad).status().code(),
            StatusCode::kInvalidArgument);
}

// reset() places the odometry frame, e.g. at a GNSS-derived pose.
TEST(LoamOdometryTest, ResetPlacesTheOdometryFrame) {
  auto odometry = LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), LoamOdometryConfig{});
  ASSERT_TRUE(odometry.ok());
  Eigen::Isometry3d T_map_start = Eigen::Isometry3d::Identity();
  T_map_start.translation() = Eigen::Vector3d(100.0, -50.0, 2.0);
  T_map_start.linear() = Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  odometry->reset(T_map_start);
  const testing::Scene scene = testing::make_street_scene();
  const testing::PlanarTrajectory trajectory(1.5, 0.0, 0.0, 1.0);
  Eigen::Isometry3d last = Eigen::Isometry3d::Identity();
  for (int k = 0; k < 4; ++k) {
    const LidarScan scan = testing::simulate_sweep(
        scene, testing::SpinningLidar::uniform16(), [&](double t) { return trajectory.T_world_lidar(t); }, 0.1 * k,
        3u + static_cast<unsigned>(k));
    auto result = odometry->process(scan);
    ASSERT_TRUE(result.ok()) << result.status();
    last = result->T_odom_lidar;
  }
  // 0.45 m forward along the start's heading.
  const Eigen::Vector3d expected = T_map_start * Eigen::Vector3d(0.45, 0.0, 0.0);
  EXPECT_LT((last.translation() - expected).norm(), 0.02) << last.translation().transpose();
}

// The odometry frame starts tilted (1 deg roll, -0.7 deg pitch: what a
// biased tilt estimate or a drifted local map gives). Without the IMU's
// gravity the error stays, the trajectory climbing off the ground; with it
// the output is levelled, the heading untouched. (Gain 0.1 instead of the
// default 0.02 so that the test converges within 60 sweeps.)
TEST(LoamOdometryTest, GravityAlignmentLevelsATiltedStart) {
  const testing::Scene scene = testing::make_street_scene();
  const testing::PlanarTrajectory trajectory(1.5, 0.35, 3.0, 6.5);
  Eigen::Isometry3d T_tilt = Eigen::Isometry3d::Identity();
  T_tilt.linear() = (Eigen::AngleAxisd(1.0 * kDeg, Eigen::Vector3d::UnitX()) *
                     Eigen::AngleAxisd(-0.7 * kDeg, Eigen::Vector3d::UnitY()))
                        .toRotationMatrix();
  std::vector<LidarScan> scans;
  for (int k = 0; k < 60; ++k) {
    scans.push_back(testing::simulate_sweep(
        scene, testing::SpinningLidar::uniform16(), [&](double t) { return trajectory.T_world_lidar(t); }, 0.1 * k,
        700u + static_cast<unsigned>(k)));
  }
  // Angle between the up directions of the estimate and the (level) truth.
  auto tilt_deg = [](const Eigen::Matrix3d& R) {
    return std::acos(std::min(1.0, (R.transpose() * Eigen::Vector3d::UnitZ()).z())) / kDeg;
  };
  auto run = [&](bool gravity, double& final_tilt_deg, double& final_yaw_error_deg) {
    LoamOdometryConfig config;
    config.gravity.enabled = gravity;
    config.gravity.gain = 0.1;
    auto odometry = LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), config);
    ASSERT_TRUE(odometry.ok()) << odometry.status();
    const Eigen::Isometry3d T_w0 = trajectory.T_world_lidar(0.0);
    odometry->reset(T_tilt);
    int applied = 0;
    for (int k = 0; k < 60; ++k) {
      const double stamp = 0.1 * k;
      auto result = odometry->process(scans[static_cast<std::size_t>(k)], trajectory.imu(stamp - 0.11, stamp + 0.11, 200.0));
      ASSERT_TRUE(result.ok()) << "sweep " << k << ": " << result.status();
      applied += result->gravity_applied ? 1 : 0;
      final_tilt_deg = tilt_deg(result->T_odom_lidar.linear());
      const Eigen::Matrix3d R_truth = (T_w0.inverse() * trajectory.T_world_lidar(stamp)).linear();
      final_yaw_error_deg = std::abs(testing::yaw_of(result->T_odom_lidar.linear()) - testing::yaw_of(R_truth)) / kDeg;
    }
    if (gravity) {
      EXPECT_GT(applied, 40);
    } else {
      EXPECT_EQ(applied, 0);
    }
  };
  double tilt_without = 0.0, yaw_without = 0.0, tilt_with = 0.0, yaw_with = 0.0;
  run(false, tilt_without, yaw_without);
  run(true, tilt_with, yaw_with);
  std::printf("tilt after 6 s: %.3f deg without gravity, %.3f deg with; yaw error %.3f / %.3f deg\n", tilt_without,
              tilt_with, yaw_without, yaw_with);
  EXPECT_GT(tilt_without, 1.0);
  EXPECT_LT(tilt_with, 0.25);
  EXPECT_LT(yaw_with, 0.5);
}

}  // namespace
}  // namespace fleetmap
