#include "localizer/ukf.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "localizer/ukf_measurements.hpp"
#include "tests/localizer/planar_motion.hpp"

namespace fleetmap {
namespace {

using testing::generate_planar_motion;
using testing::NoisyImu;
using testing::PlanarSample;

constexpr double kDt = 0.01;  // 100 Hz IMU

ErrorCovariance initial_covariance(double pos_std, double vel_std, double att_std, double gyro_bias_std,
                                   double accel_bias_std) {
  ErrorCovariance P = ErrorCovariance::Zero();
  auto set = [&](int index, int size, double std) {
    for (int k = 0; k < size; ++k) P(index + k, index + k) = std * std;
  };
  set(ErrorIndex::kPosition, 3, pos_std);
  set(ErrorIndex::kVelocity, 3, vel_std);
  set(ErrorIndex::kOrientation, 3, att_std);
  set(ErrorIndex::kGyroBias, 3, gyro_bias_std);
  set(ErrorIndex::kAccelBias, 3, accel_bias_std);
  set(ErrorIndex::kWheelScale, 1, 0.05);
  set(ErrorIndex::kGnssBias, 2, 1.0);
  return P;
}

TEST(ErrorStateUkf, RejectsInvalidResetAndGaps) {
  ErrorStateUkf ukf;
  NavState x;
  ErrorCovariance not_pd = ErrorCovariance::Identity();
  not_pd(3, 3) = -1.0;
  EXPECT_EQ(ukf.reset(x, not_pd).code(), StatusCode::kInvalidArgument);
  ErrorCovariance nan = ErrorCovariance::Identity();
  nan(0, 0) = std::nan("");
  EXPECT_EQ(ukf.reset(x, nan).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ukf.predict(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 9.8), 0.01).code(),
            StatusCode::kFailedPrecondition);
  ASSERT_TRUE(ukf.reset(x, ErrorCovariance::Identity() * 1e-4).ok());
  EXPECT_EQ(ukf.predict(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 9.8), 5.0).code(), StatusCode::kOutOfRange);
  EXPECT_EQ(ukf.predict(Eigen::Vector3d(std::nan(""), 0, 0), Eigen::Vector3d(0, 0, 9.8), 0.01).code(),
            StatusCode::kInvalidArgument);
  // A stamp in the past is a no-op, not an error.
  EXPECT_TRUE(ukf.predict(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 9.8), -1.0).ok());
}

// A static, level IMU with biases; zero-velocity, position and heading
// updates at 10 Hz: the filter must not drift and must learn the gyro biases
// and the vertical accelerometer bias (horizontal accel bias is unobservable
// from tilt when static, so it is not asserted).
TEST(ErrorStateUkf, StaticImuStaysPutAndEstimatesBias) {
  const auto samples = generate_planar_motion([](double) { return 0.0; }, [](double) { return 0.0; }, 120.0, kDt);
  NoisyImu imu;
  imu.gyro_bias = {0.004, -0.003, 0.005};
  imu.accel_bias = {0.0, 0.0, 0.08};
  ErrorStateUkf ukf;
  ASSERT_TRUE(ukf.reset(samples[0].truth, initial_covariance(0.1, 0.1, 0.02, 0.01, 0.1)).ok());
  for (std::size_t i = 1; i < samples.size(); ++i) {
    PlanarSample s = samples[i];
    imu.corrupt(s, kDt);
    ASSERT_TRUE(ukf.predict(s.gyro_radps, s.accel_mps2, s.stamp_s).ok());
    if (i % 10 == 0) {
      update_zero_velocity(ukf, 0.01);
      update_gnss_position(ukf, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), 0.05, 0.05, false);
      update_yaw(ukf, 0.0, 0.005);
    }
  }
  const NavState& x = ukf.state();
  EXPECT_LT(x.position_m.norm(), 0.05) << x.position_m.transpose();
  EXPECT_LT(x.velocity_mps.norm(), 0.02);
  EXPECT_NEAR(x.gyro_bias_radps.x(), imu.gyro_bias.x(), 5e-4);
  EXPECT_NEAR(x.gyro_bias_radps.y(), imu.gyro_bias.y(), 5e-4);
  EXPECT_NEAR(x.gyro_bias_radps.z(), imu.gyro_bias.z(), 5e-4);
  EXPECT_NEAR(x.accel_bias_mps2.z(), imu.accel_bias.z(), 0.01);
  EXPECT_LT(std::abs(yaw_of(x.q_map_base)), 0.01);
}

struct TrackingStats {
  double max_position_error_m = 0.0;
  double max_yaw_error_rad = 0.0;
  double mean_nis = 0.0;
  int updates = 0;
  double max_yaw_error_over_std = 0.0;  // consistency of the reported yaw std
};

// Drives a straight-turn-straight-turn loop with a noisy, biased IMU and
// position fixes of std `fix_std` every `fix_every` IMU samples.
TrackingStats track_loop(double fix_std, int fix_every, std::uint64_t seed, bool nonholonomic = false) {
  const auto speed = [](double t) { return t < 2.0 ? 0.75 * t : 1.5; };
  const auto yaw_rate = [](double t) {
    const double phase = std::fmod(t, 40.0);
    return (phase > 20.0 && phase < 30.0) ? 0.25 : 0.0;  // a 143° turn each lap
  };
  const auto samples = generate_planar_motion(speed, yaw_rate, 120.0, kDt, 0.3);
  NoisyImu imu;
  imu.rng.seed(seed);
  imu.gyro_bias = {0.002, -0.001, 0.003};
  imu.accel_bias = {0.03, -0.02, 0.05};
  std::mt19937_64 rng(seed + 1);
  std::normal_distribution<double> n(0.0, 1.0);

  UkfSettings settings;
  ErrorStateUkf ukf(settings);
  NavState start = samples[0].truth;
  start.position_m += Eigen::Vector3d(0.3, -0.2, 0.0);
  start.q_map_base = start.q_map_base * so3_exp(Eigen::Vector3d(0.0, 0.0, 0.03));
  EXPECT_TRUE(ukf.reset(start, initial_covariance(0.5, 0.2, 0.05, 0.005, 0.1)).ok());

  TrackingStats stats;
  double nis_sum = 0.0;
  for (std::size_t i = 1; i < samples.size(); ++i) {
    PlanarSample s = samples[i];
    imu.corrupt(s, kDt);
    EXPECT_TRUE(ukf.predict(s.gyro_radps, s.accel_mps2, s.stamp_s).ok());
    if (i % static_cast<std::size_t>(fix_every) == 0) {
      const Eigen::Vector3d fix = s.truth.position_m + fix_std * Eigen::Vector3d(n(rng), n(rng), n(rng));
      const auto r = update_gnss_position(ukf, fix, Eigen::Vector3d::Zero(), fix_std, fix_std, false);
      EXPECT_TRUE(r.accepted);
      if (nonholonomic) update_nonholonomic(ukf, 0.02);
      if (s.stamp_s > 20.0) {  // after convergence of the initial error
        nis_sum += r.nis;
        ++stats.updates;
      }
    }
    if (s.stamp_s > 20.0) {
      const NavState& x = ukf.state();
      stats.max_position_error_m = std::max(stats.max_position_error_m, (x.position_m - s.truth.position_m).norm());
      const double yaw_error = std::abs(wrap_angle_rad(yaw_of(x.q_map_base) - yaw_of(s.truth.q_map_base)));
      stats.max_yaw_error_rad = std::max(stats.max_yaw_error_rad, yaw_error);
      const double yaw_std = std::sqrt(ukf.covariance()(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2));
      stats.max_yaw_error_over_std = std::max(stats.max_yaw_error_over_std, yaw_error / yaw_std);
    }
  }
  stats.mean_nis = stats.updates > 0 ? nis_sum / stats.updates : 0.0;
  return stats;
}

// Position fixes alone observe yaw only while the robot accelerates or turns
// (at constant velocity the specific force has no horizontal part), so yaw
// may wander between turns: it must stay within what the filter reports.
TEST(ErrorStateUkf, TracksStraightAndTurningMotionWithPositionFixes) {
  const TrackingStats stats = track_loop(0.05, 50, 7);  // 2 Hz fixes, 5 cm
  EXPECT_LT(stats.max_position_error_m, 0.25);
  EXPECT_LT(stats.max_yaw_error_rad, 15.0 * M_PI / 180.0);
  EXPECT_LT(stats.max_yaw_error_over_std, 4.0);
}

// The non-holonomic constraint ties the velocity direction to yaw, which
// then stays within a degree even on the straights.
TEST(ErrorStateUkf, NonholonomicConstraintMakesYawObservable) {
  const TrackingStats stats = track_loop(0.05, 50, 7, /*nonholonomic=*/true);
  EXPECT_LT(stats.max_position_error_m, 0.15);
  EXPECT_LT(stats.max_yaw_error_rad, 1.0 * M_PI / 180.0);
}

// With the filter's noise model equal to the simulation's, the NIS of the
// position updates averages the measurement dimension (3): the 95% interval
// of the mean of N χ²(3) draws is about 3 ± 1.96·sqrt(6/N).
TEST(ErrorStateUkf, NisIsConsistent) {
  const TrackingStats stats = track_loop(0.1, 10, 11);  // 10 Hz fixes, 10 cm
  ASSERT_GT(stats.updates, 500);
  const double half_width = 3.0 * std::sqrt(6.0 / stats.updates);  // generous: ~3σ of the mean
  EXPECT_NEAR(stats.mean_nis, 3.0, half_width + 0.3) << "updates " << stats.updates;
}

TEST(ErrorStateUkf, GateRejectsOutlierFix) {
  ErrorStateUkf ukf;
  ASSERT_TRUE(ukf.reset(NavState{}, initial_covariance(0.1, 0.1, 0.01, 0.001, 0.01)).ok());
  const auto r = update_gnss_position(ukf, Eigen::Vector3d(5.0, 0.0, 0.0), Eigen::Vector3d::Zero(), 0.1, 0.1,
                                      false, /*gate_nis=*/16.0);
  EXPECT_FALSE(r.accepted);
  EXPECT_GT(r.nis, 16.0);
  EXPECT_LT(ukf.state().position_m.norm(), 1e-12);
}

TEST(ErrorStateUkf, PoseUpdateWithTightCovariancePullsToMeasurement) {
  ErrorStateUkf ukf;
  ASSERT_TRUE(ukf.reset(NavState{}, initial_covariance(1.0, 0.1, 0.1, 0.001, 0.01)).ok());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.5, -0.4, 0.1);
  T.linear() = quaternion_from_rpy(0.01, -0.02, 0.15).toRotationMatrix();
  const Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Identity() * 1e-6;
  const auto r = update_pose(ukf, T, cov);
  ASSERT_TRUE(r.accepted);
  EXPECT_LT((ukf.state().position_m - T.translation()).norm(), 2e-3);
  EXPECT_LT(so3_log(Eigen::Quaterniond(T.linear()).conjugate() * ukf.state().q_map_base).norm(), 2e-3);
}

// Straight drive with a wheel encoder that reads 4% high and position fixes:
// the scale state converges to 1.04.
TEST(ErrorStateUkf, EstimatesWheelScale) {
  const auto samples = generate_planar_motion([](double t) { return t < 2.0 ? t : 2.0; },
                                              [](double t) { return 0.05 * std::sin(0.1 * t); }, 90.0, kDt);
  NoisyImu imu;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  ErrorStateUkf ukf;
  ASSERT_TRUE(ukf.reset(samples[0].truth, initial_covariance(0.1, 0.05, 0.01, 0.002, 0.05)).ok());
  for (std::size_t i = 1; i < samples.size(); ++i) {
    PlanarSample s = samples[i];
    imu.corrupt(s, kDt);
    ASSERT_TRUE(ukf.predict(s.gyro_radps, s.accel_mps2, s.stamp_s).ok());
    if (i % 2 == 0) {
      const double measured = 1.04 * s.truth.forward_speed_mps() + 0.02 * n(rng);
      update_wheel_speed(ukf, measured, 0.02, true);
    }
    if (i % 20 == 0) {
      update_gnss_position(ukf, s.truth.position_m + 0.05 * Eigen::Vector3d(n(rng), n(rng), n(rng)),
                           Eigen::Vector3d::Zero(), 0.05, 0.05, false);
    }
  }
  EXPECT_NEAR(ukf.state().wheel_scale, 1.04, 0.005);
}

// GNSS with a constant 0.5 m bias east plus precise pose fixes: with the
// bias in the model, the filter attributes the offset to the bias state and
// the position stays on the pose fixes.
TEST(ErrorStateUkf, EstimatesGnssBiasAgainstPoseFixes) {
  ErrorStateUkf ukf;
  ErrorCovariance P = initial_covariance(0.5, 0.1, 0.01, 0.001, 0.01);
  ASSERT_TRUE(ukf.reset(NavState{}, P).ok());
  const Eigen::Vector3d gnss_bias(0.5, -0.2, 0.0);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 1; i <= 600; ++i) {
    const double t = i * kDt;
    ASSERT_TRUE(ukf.predict(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 9.80665), t).ok());
    if (i % 20 == 0) {
      update_gnss_position(ukf, gnss_bias + 0.1 * Eigen::Vector3d(n(rng), n(rng), 0.0), Eigen::Vector3d::Zero(),
                           0.1, 0.2, true);
    }
    if (i % 10 == 0) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = 0.02 * Eigen::Vector3d(n(rng), n(rng), n(rng));
      update_pose(ukf, T, Eigen::Matrix<double, 6, 6>::Identity() * 4e-4);
    }
  }
  EXPECT_NEAR(ukf.state().gnss_bias_m.x(), 0.5, 0.05);
  EXPECT_NEAR(ukf.state().gnss_bias_m.y(), -0.2, 0.05);
  EXPECT_LT(ukf.state().position_m.head<2>().norm(), 0.03);
}

}  // namespace
}  // namespace fleetmap
