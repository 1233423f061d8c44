// The IMU motion prior of LOAM's degenerate directions
// (repair/loam_motion_prior.hpp): the filter learns the accelerometer bias
// while LOAM measures every direction and then carries the unmeasured one;
// the registration steps degenerate directions onto the prior; and in a
// corridor (walls only parallel to the motion) the odometry keeps the
// along-track distance only with the prior.
#include "repair/loam_motion_prior.hpp"

#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "repair/loam_odometry.hpp"
#include "repair/loam_registration.hpp"
#include "tests/repair/synthetic_lidar_scene.hpp"

namespace fleetmap {
namespace {

constexpr double kG = 9.80665;

// A lidar (IMU at the same point, same axes) moving on a smooth 3-D curve
// and turning, so that a body-frame bias is not a world-frame constant.
struct WigglyMotion {
  Eigen::Vector3d p(double t) const { return {3.0 * std::sin(0.2 * t), 2.0 * std::cos(0.13 * t), 0.2 * std::sin(0.5 * t)}; }
  Eigen::Vector3d a(double t) const {
    return {-0.12 * std::sin(0.2 * t), -2.0 * 0.0169 * std::cos(0.13 * t), -0.05 * std::sin(0.5 * t)};
  }
  double yaw(double t) const { return 0.3 * t; }
  Eigen::Matrix3d R(double t) const { return Eigen::AngleAxisd(yaw(t), Eigen::Vector3d::UnitZ()).toRotationMatrix(); }
  // Ideal specific force f = R^T (a - g), g = (0, 0, -G), plus the bias.
  ImuSample sample(double t, const Eigen::Vector3d& bias) const {
    ImuSample s;
    s.stamp_s = t;
    s.angular_velocity_radps = Eigen::Vector3d(0.0, 0.0, 0.3);
    s.linear_acceleration_mps2 = R(t).transpose() * (a(t) + Eigen::Vector3d(0.0, 0.0, kG)) + bias;
    return s;
  }
};

TEST(LoamMotionFilter, LearnsTheAccelerometerBiasAndCarriesAnUnmeasuredDirection) {
  const WigglyMotion motion;
  const Eigen::Vector3d bias(0.03, -0.02, 0.015);
  LoamMotionPriorConfig config;
  config.enabled = true;
  LoamMotionFilter filter(config, Eigen::Isometry3d::Identity());
  filter.reset(0.0, motion.p(0.0));
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.01);
  const Eigen::Vector3d g(0.0, 0.0, -kG);
  std::vector<ImuSample> imu;
  const double sweep = 0.1;
  auto run = [&](double t_begin, double t_end, const Eigen::Matrix3d& information) {
    for (double t = t_begin; t < t_end - 1e-9; t += sweep) {
      imu.clear();
      for (int i = 0; i <= 10; ++i) imu.push_back(motion.sample(t + 0.01 * i, bias));  // 100 Hz, overlapping
      filter.propagate(imu, t + sweep, motion.R(t), motion.R(t + sweep), g);
      const Eigen::Vector3d measured = motion.p(t + sweep) + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      filter.update_position(measured, information);
    }
  };
  // 60 s with every direction measured: velocity and bias are learnt.
  run(0.0, 60.0, Eigen::Matrix3d::Identity());
  std::printf("bias after 60 s: %.4f %.4f %.4f (true %.4f %.4f %.4f)\n", filter.accel_bias_mps2().x(),
              filter.accel_bias_mps2().y(), filter.accel_bias_mps2().z(), bias.x(), bias.y(), bias.z());
  EXPECT_LT((filter.accel_bias_mps2() - bias).norm(), 3e-3);
  EXPECT_TRUE(filter.ready());

  // 20 s with world x unmeasured (a corridor along x): the filter's x comes
  // from the IMU alone. With the bias left unknown it would be off by
  // about 0.5 * 0.03 * 20^2 = 6 m.
  Eigen::Matrix3d no_x = Eigen::Matrix3d::Identity();
  no_x(0, 0) = 0.0;
  run(60.0, 80.0, no_x);
  const double x_error = std::abs(filter.position_m().x() - motion.p(80.0).x());
  std::printf("x error after 20 s unmeasured: %.3f m\n", x_error);
  EXPECT_LT(x_error, 0.5);
  EXPECT_LT(std::abs(filter.position_m().y() - motion.p(80.0).y()), 0.05);
}

// Cruising at 1.4 m/s along x; after 20 s x goes unmeasured and the
// accelerometer shows a 0.015 m/s^2 leak (a 0.09 deg pitch error): the
// deadband holds the speed, without it the leak is integrated.
TEST(LoamMotionFilter, HoldsTheSpeedAgainstASmallLeakWhereUnmeasured) {
  auto run = [](double deadband_mps2) {
    LoamMotionPriorConfig config;
    config.enabled = true;
    config.unmeasured_accel_deadband_mps2 = deadband_mps2;
    LoamMotionFilter filter(config, Eigen::Isometry3d::Identity());
    filter.reset(0.0, Eigen::Vector3d::Zero());
    const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    const Eigen::Vector3d g(0.0, 0.0, -kG);
    Eigen::Matrix3d no_x = Eigen::Matrix3d::Identity();
    no_x(0, 0) = 0.0;
    std::vector<ImuSample> imu(11);
    for (int k = 0; k < 800; ++k) {
      const double t = 0.1 * k;
      const bool blind = t >= 20.0;
      for (int i = 0; i <= 10; ++i) {
        imu[static_cast<std::size_t>(i)].stamp_s = t + 0.01 * i;
        imu[static_cast<std::size_t>(i)].linear_acceleration_mps2 = Eigen::Vector3d(blind ? 0.015 : 0.0, 0.0, kG);
      }
      filter.propagate(imu, t + 0.1, R, R, g);
      filter.update_position(Eigen::Vector3d(1.4 * (t + 0.1), 0.0, 0.0),
                             blind ? no_x : Eigen::Matrix3d::Identity());
    }
    return filter.position_m().x() - 1.4 * 80.0;
  };
  const double held = run(0.05), integrated = run(0.0);
  std::printf("x error after 60 s blind with a 0.015 m/s^2 leak: %.2f m held, %.2f m integrated\n", held, integrated);
  EXPECT_LT(std::abs(held), 0.5);
  EXPECT_GT(std::abs(integrated), 10.0);
}

TEST(LoamMotionFilter, TranslationalInformationMarginalisesRotation) {
  // x is seen only together with yaw (a lever arm): alone it is free.
  Matrix6d H = Matrix6d::Identity();
  H(0, 0) = 1.0;
  H(5, 5) = 1.0;
  H(0, 5) = H(5, 0) = 1.0;  // rank one in (x, yaw)
  H(5, 5) += 1e-9;
  const Eigen::Matrix3d S = translational_information(H);
  EXPECT_NEAR(S(0, 0), 0.0, 1e-6);
  EXPECT_NEAR(S(1, 1), 1.0, 1e-9);
  EXPECT_NEAR(S(2, 2), 1.0, 1e-9);
}

TEST(LoamRegistrationPrior, DegenerateDirectionsStepOntoThePrior) {
  // Normal equations that see y and z and all rotations, nothing along x.
  NormalEquations eq;
  eq.count = 100;
  eq.H = 100.0 * Matrix6d::Identity();
  eq.H(0, 0) = 0.0;
  eq.g = Vector6d::Zero();
  eq.g(1) = -100.0 * 0.2;  // the lidar wants +0.2 m in y
  StepPrior prior;
  prior.delta << 0.7, -0.5, 0.0, 0.0, 0.0, 0.0;  // the IMU says +0.7 m in x (and -0.5 in y)
  prior.eigenvalue = 0.02;
  const SolveStep with = solve_step(eq, 0.0, 0.02, 0.001, &prior);
  EXPECT_EQ(with.prior_directions, 1);
  EXPECT_NEAR(with.delta(0), 0.7, 1e-9);  // x from the prior
  EXPECT_NEAR(with.delta(1), 0.2, 1e-9);  // y from the lidar, the prior ignored
  const SolveStep without = solve_step(eq, 0.0, 0.02, 0.001);
  EXPECT_EQ(without.prior_directions, 0);
  EXPECT_NEAR(without.delta(0), 0.0, 1e-9);  // frozen
  // increment_towards is apply_increment's inverse.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity(), T_prior = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1, -2, 0.5);
  T_prior.linear() = Eigen::AngleAxisd(-0.2, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  T_prior.translation() = Eigen::Vector3d(3, 1, -1);
  const Eigen::Isometry3d back = apply_increment(increment_towards(T, T_prior), T);
  EXPECT_LT((back.matrix() - T_prior.matrix()).norm(), 1e-9);
}

// Straight along +x at 1.8 m: 1.5 m/s, braking at 0.5 m/s^2 from t_brake
// for 2 s, then 0.5 m/s.
struct BrakingTrajectory {
  double t_brake = 4.5;
  double x(double t) const {
    if (t <= t_brake) return 1.5 * t;
    const double u = std::min(t - t_brake, 2.0);
    const double x_brake = 1.5 * t_brake + 1.5 * u - 0.25 * u * u;
    return x_brake + 0.5 * std::max(0.0, t - t_brake - 2.0);
  }
  double a(double t) const { return t > t_brake && t < t_brake + 2.0 ? -0.5 : 0.0; }
  Eigen::Isometry3d T_world_lidar(double t) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(x(t), 0.0, 1.8);
    return T;
  }
  std::vector<ImuSample> imu(double t0, double t1) const {
    std::vector<ImuSample> out;
    for (double t = t0; t <= t1 + 1e-9; t += 0.005) {
      ImuSample s;
      s.stamp_s = t;
      s.linear_acceleration_mps2 = Eigen::Vector3d(a(t), 0.0, kG);
      out.push_back(s);
    }
    return out;
  }
};

// A corridor (ground, two walls along x) with a cross wall behind the start
// that leaves the lidar's 12 m range after ~4 s: from then on nothing
// constrains x, and the robot brakes.
TEST(LoamMotionPriorCorridor, HoldsTheAlongTrackDistanceWhereTheLidarIsBlind) {
  testing::Scene corridor;
  corridor.boxes = {{0.0, 5.0, 200.0, 0.25, 6.0, 0.0}, {0.0, -5.0, 200.0, 0.25, 6.0, 0.0}, {-6.0, 0.0, 0.25, 4.7, 6.0, 0.0}};
  testing::SpinningLidar lidar = testing::SpinningLidar::uniform16();
  lidar.max_range_m = 12.0;
  const BrakingTrajectory trajectory;
  constexpr int kSweeps = 80;
  std::vector<LidarScan> scans;
  for (int k = 0; k < kSweeps; ++k) {
    scans.push_back(testing::simulate_sweep(
        corridor, lidar, [&](double t) { return trajectory.T_world_lidar(t); }, 0.1 * k, 900u + static_cast<unsigned>(k)));
  }
  auto run = [&](bool prior, int& degenerate_sweeps, int& prior_sweeps) {
    LoamOdometryConfig config;
    config.features.max_range_m = lidar.max_range_m;
    config.motion_prior.enabled = prior;
    config.motion_prior.warmup_s = 1.5;  // a short test: the cross wall is seen for ~4 s
    auto odometry = LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), config);
    EXPECT_TRUE(odometry.ok()) << odometry.status();
    odometry->reset(trajectory.T_world_lidar(0.0));
    degenerate_sweeps = prior_sweeps = 0;
    double x = 0.0;
    for (int k = 0; k < kSweeps; ++k) {
      const double stamp = 0.1 * k;
      auto result = odometry->process(scans[static_cast<std::size_t>(k)], trajectory.imu(stamp - 0.11, stamp + 0.11));
      EXPECT_TRUE(result.ok()) << "sweep " << k << ": " << result.status();
      if (!result.ok()) return 1e9;
      degenerate_sweeps += result->degenerate() ? 1 : 0;
      prior_sweeps += result->prior_directions > 0 ? 1 : 0;
      x = result->T_odom_lidar.translation().x();
    }
    return x - trajectory.x(0.1 * (kSweeps - 1));
  };
  int degenerate_without = 0, prior_without = 0, degenerate_with = 0, prior_with = 0;
  const double error_without = run(false, degenerate_without, prior_without);
  const double error_with = run(true, degenerate_with, prior_with);
  std::printf("along-track error after %.1f m: %.3f m without the prior (%d degenerate sweeps), %.3f m with it "
              "(%d sweeps took it)\n",
              trajectory.x(0.1 * (kSweeps - 1)), error_without, degenerate_without, error_with, prior_with);
  EXPECT_GT(degenerate_without, 20);  // the test is a corridor for a good part
  EXPECT_EQ(prior_without, 0);
  EXPECT_GT(prior_with, 20);
  EXPECT_GT(std::abs(error_without), 1.0);  // the lidar alone loses the braking
  EXPECT_LT(std::abs(error_with), 0.3);
}

}  // namespace
}  // namespace fleetmap
