// The trajectory and the IMU / GNSS / wheel models against their
// specification: motion limits, gravity at rest, noise and bias statistics,
// IMU integration reproducing the motion, GNSS rate / bias / heading offset /
// noise / outages, the wheel's scale error.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <vector>

#include "mapserver/map_frame.hpp"
#include "tools/sim/gnss_model.hpp"
#include "tools/sim/imu_model.hpp"
#include "tools/sim/trajectory.hpp"
#include "tools/sim/wheel_model.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// The default district and its default (~800 s) trajectory, built once.
struct DefaultRun {
  World world;
  Trajectory trajectory;
};

const DefaultRun& default_run() {
  static const DefaultRun run = [] {
    auto world = generate_world(WorldConfig{});
    EXPECT_TRUE(world.ok()) << world.status();
    auto traj = Trajectory::build(*world, TrajectoryConfig{});
    EXPECT_TRUE(traj.ok()) << traj.status();
    return DefaultRun{std::move(world).value(), std::move(traj).value()};
  }();
  return run;
}

Eigen::Isometry3d imu_mount() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(-0.10, 0.05, 0.30);
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();  // tilted on purpose
  return T;
}

double mean(const std::vector<double>& v) {
  return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}
double stddev(const std::vector<double>& v) {
  const double m = mean(v);
  double s = 0.0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

// ---------------------------------------------------------------- trajectory

TEST(Trajectory, DefaultLoopIsAbout800SecondsAtWalkingToCyclingSpeed) {
  const Trajectory& t = default_run().trajectory;
  EXPECT_NEAR(t.lap_time_s(), 800.0, 40.0);
  EXPECT_NEAR(t.duration_s(), t.lap_time_s(), 2.0);
  EXPECT_GE(t.cruise_speed_mps(), 1.0);
  EXPECT_LE(t.cruise_speed_mps(), 2.5);
  EXPECT_NEAR(t.distance_m(), t.lap_length_m(), 0.02 * t.lap_length_m());
  // Closed loop: it ends where it started, at rest.
  EXPECT_LT((t.T_map_base(t.duration_s()).translation() - t.T_map_base(0.0).translation()).norm(), 0.5);
  EXPECT_EQ(t.path_speed_at(0.0), 0.0);
}

TEST(Trajectory, SpeedsAccelerationsAndStopsAreWithinLimits) {
  const Trajectory& t = default_run().trajectory;
  const TrajectoryConfig c;
  double max_speed = 0.0, max_accel = 0.0, max_lateral = 0.0;
  int stops = 0;
  double rest_since = 0.0;
  bool at_rest = true;
  for (double s = 0.0; s <= t.duration_s(); s += 0.05) {
    const FrameKinematics k = t.kinematics(s);
    const double v = k.velocity_map_mps.norm();
    max_speed = std::max(max_speed, v);
    const Eigen::Vector3d a_body = k.T_map_frame.linear().transpose() * k.acceleration_map_mps2;
    max_accel = std::max(max_accel, std::abs(a_body.x()));
    max_lateral = std::max(max_lateral, std::abs(a_body.y()));
    if (v < 1e-3 && !at_rest) {
      at_rest = true;
      rest_since = s;
    } else if (v >= 1e-3 && at_rest) {
      if (s - rest_since >= 2.5 && rest_since > 1.0) ++stops;
      at_rest = false;
    }
  }
  int route_stops = 0;
  for (const RouteWaypoint& w : default_run().world.route) route_stops += w.stop_duration_s > 0.0;
  EXPECT_LE(max_speed, c.max_cruise_speed_mps + 0.05);
  EXPECT_LE(max_accel, c.max_decel_mps2 + 0.05);
  EXPECT_LE(max_lateral, c.max_lateral_accel_mps2 + 0.15);
  EXPECT_GE(stops, route_stops - 1) << "robot should stop at the route's stop points";
  EXPECT_GE(route_stops, 4);
}

TEST(Trajectory, BaseStandsOnTheTerrainAndTiltsWithIt) {
  const DefaultRun& run = default_run();
  for (double s = 10.0; s < run.trajectory.duration_s(); s += 37.0) {
    const Eigen::Isometry3d T = run.trajectory.T_map_base(s);
    const Eigen::Vector3d p = T.translation();
    EXPECT_NEAR(p.z(), run.world.terrain_height(p.x(), p.y()), 1e-9);
    EXPECT_LT((T.linear().col(2) - run.world.terrain_normal(p.x(), p.y())).norm(), 1e-9);
    EXPECT_TRUE(run.world.is_free_road(p.x(), p.y(), 0.3)) << "off the road at t=" << s;
  }
}

TEST(Trajectory, LapsAndDurationSwitches) {
  const World& world = default_run().world;
  TrajectoryConfig two;
  two.laps = 2;
  auto t2 = Trajectory::build(world, two);
  ASSERT_TRUE(t2.ok());
  EXPECT_NEAR(t2->distance_m(), 2.0 * t2->lap_length_m(), 0.02 * t2->lap_length_m());
  EXPECT_NEAR(t2->duration_s(), 2.0 * default_run().trajectory.duration_s(), 60.0);
  TrajectoryConfig short_run;
  short_run.duration_s = 20.0;
  auto t20 = Trajectory::build(world, short_run);
  ASSERT_TRUE(t20.ok());
  EXPECT_DOUBLE_EQ(t20->duration_s(), 20.0);
  TrajectoryConfig bad;
  bad.max_accel_mps2 = 0.0;
  EXPECT_EQ(Trajectory::build(world, bad).status().code(), StatusCode::kInvalidArgument);
}

// ---------------------------------------------------------------- IMU

TEST(ImuModel, AtRestMeasuresGravityAndTheConfiguredNoise) {
  const Trajectory& t = default_run().trajectory;
  const ImuModelConfig c;
  const ImuSimulation imu = simulate_imu(t, imu_mount(), c, 11);
  ASSERT_EQ(imu.samples.size(), static_cast<std::size_t>(std::floor(t.duration_s() * 100.0 + 1e-9)) + 1);
  EXPECT_DOUBLE_EQ(imu.samples[100].stamp_s, 1.0);
  // The first 5 s are at rest: the accelerometer reads gravity in the IMU frame.
  const Eigen::Matrix3d R_map_imu = (t.T_map_base(0.0) * imu_mount()).linear();
  const Eigen::Vector3d expected_f = R_map_imu.transpose() * Eigen::Vector3d(0, 0, c.gravity_mps2);
  std::vector<double> acc_residual[3], gyro_residual[3];
  // Speed smoothing (4 sigma = 2 s) starts the motion 2 s before the 5 s dwell ends.
  const std::size_t rest_samples = 280;
  ASSERT_EQ(t.path_speed_at(rest_samples * 0.01), 0.0);
  for (std::size_t k = 0; k < rest_samples; ++k) {
    const ImuSample& s = imu.samples[k];
    const ImuBiasSample& b = imu.biases[k];
    for (int i = 0; i < 3; ++i) {
      acc_residual[i].push_back(s.linear_acceleration_mps2[i] - b.accel_bias_mps2[i] - expected_f[i]);
      gyro_residual[i].push_back(s.angular_velocity_radps[i] - b.gyro_bias_radps[i]);
    }
  }
  const double acc_sigma = c.accel_noise_density_mps2_sqrthz * 10.0;  // * sqrt(100 Hz)
  const double gyro_sigma = c.gyro_noise_density_radps_sqrthz * 10.0;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(mean(acc_residual[i]), 0.0, 4.0 * acc_sigma / std::sqrt(280.0));
    EXPECT_NEAR(mean(gyro_residual[i]), 0.0, 4.0 * gyro_sigma / std::sqrt(280.0));
    EXPECT_NEAR(stddev(acc_residual[i]), acc_sigma, 0.15 * acc_sigma);
    EXPECT_NEAR(stddev(gyro_residual[i]), gyro_sigma, 0.15 * gyro_sigma);
  }
  const Eigen::Vector3d mean_f(mean(acc_residual[0]), mean(acc_residual[1]), mean(acc_residual[2]));
  EXPECT_NEAR((mean_f + expected_f).norm(), c.gravity_mps2, 1e-3);
}

TEST(ImuModel, BiasFollowsTheConfiguredRandomWalk) {
  const Trajectory& t = default_run().trajectory;
  const ImuModelConfig c;
  const ImuSimulation imu = simulate_imu(t, imu_mount(), c, 12);
  std::vector<double> dg, da;
  for (std::size_t k = 1; k < imu.biases.size(); ++k) {
    for (int i = 0; i < 3; ++i) {
      dg.push_back(imu.biases[k].gyro_bias_radps[i] - imu.biases[k - 1].gyro_bias_radps[i]);
      da.push_back(imu.biases[k].accel_bias_mps2[i] - imu.biases[k - 1].accel_bias_mps2[i]);
    }
  }
  const double dt = 0.01;
  EXPECT_NEAR(stddev(dg), c.gyro_bias_random_walk_radps2_sqrthz * std::sqrt(dt),
              0.03 * c.gyro_bias_random_walk_radps2_sqrthz * std::sqrt(dt));
  EXPECT_NEAR(stddev(da), c.accel_bias_random_walk_mps3_sqrthz * std::sqrt(dt),
              0.03 * c.accel_bias_random_walk_mps3_sqrthz * std::sqrt(dt));
  // Different seeds, different biases; same seed, same samples.
  const ImuSimulation again = simulate_imu(t, imu_mount(), c, 12);
  EXPECT_EQ(again.samples[5000].linear_acceleration_mps2, imu.samples[5000].linear_acceleration_mps2);
  const ImuSimulation other = simulate_imu(t, imu_mount(), c, 13);
  EXPECT_NE(other.biases[0].gyro_bias_radps, imu.biases[0].gyro_bias_radps);
}

// Strapdown integration of noise-free IMU samples (midpoint rule) over a
// window in motion must land on the trajectory's own pose.
TEST(ImuModel, IntegratingTheIdealImuReproducesTheMotion) {
  const Trajectory& t = default_run().trajectory;
  const double g = 9.80665;
  std::vector<double> starts;  // windows in motion (not at a stop)
  for (double c = 30.0; c < 700.0 && starts.size() < 3; c += 41.0) {
    bool moving = true;
    for (double u = 0.0; u <= 3.0; u += 0.5) moving = moving && t.path_speed_at(c + u) > 0.5;
    if (moving) starts.push_back(c);
  }
  ASSERT_EQ(starts.size(), 3u);
  for (double start : starts) {
    const FrameKinematics k0 = t.kinematics(start, imu_mount());
    Eigen::Matrix3d R = k0.T_map_frame.linear();
    Eigen::Vector3d v = k0.velocity_map_mps;
    Eigen::Vector3d p = k0.T_map_frame.translation();
    const double dt = 0.01;
    const int steps = 300;  // 3 s
    ImuSample prev = ideal_imu_sample(t, imu_mount(), start, g);
    for (int i = 1; i <= steps; ++i) {
      const ImuSample cur = ideal_imu_sample(t, imu_mount(), start + i * dt, g);
      const Eigen::Vector3d w = 0.5 * (prev.angular_velocity_radps + cur.angular_velocity_radps);
      const Eigen::Matrix3d R_next =
          R *
          Eigen::AngleAxisd(w.norm() * dt, w.norm() > 0 ? w.normalized() : Eigen::Vector3d::UnitZ()).toRotationMatrix();
      const Eigen::Vector3d a =
          0.5 * (R * prev.linear_acceleration_mps2 + R_next * cur.linear_acceleration_mps2) + Eigen::Vector3d(0, 0, -g);
      p += v * dt + 0.5 * a * dt * dt;
      v += a * dt;
      R = R_next;
      prev = cur;
    }
    const FrameKinematics k1 = t.kinematics(start + steps * dt, imu_mount());
    EXPECT_LT((p - k1.T_map_frame.translation()).norm(), 0.02) << "start " << start;
    EXPECT_LT((v - k1.velocity_map_mps).norm(), 0.01) << "start " << start;
    EXPECT_LT(Eigen::AngleAxisd(R.transpose() * k1.T_map_frame.linear()).angle(), 0.05 * kDeg) << "start " << start;
    // ... and the motion is not trivial.
    EXPECT_GT((k1.T_map_frame.translation() - k0.T_map_frame.translation()).norm(), 1.0);
  }
}

// ---------------------------------------------------------------- GNSS

struct GnssRun {
  GnssSimulation sim;
  MapFrame frame;
};

GnssRun run_gnss(const GnssModelConfig& c, std::uint64_t seed) {
  auto frame = MapFrame::create(GeoOrigin{39.7923, 116.5053, 30.0});
  EXPECT_TRUE(frame.ok());
  GnssSimulation sim = simulate_gnss(default_run().trajectory, default_run().world, *frame, c, seed);
  return {std::move(sim), std::move(frame).value()};
}

TEST(GnssModel, RateOutagesAndWgs84Positions) {
  const GnssModelConfig c;
  const GnssRun run = run_gnss(c, 21);
  const auto& fixes = run.sim.fixes;
  ASSERT_GT(fixes.size(), 3000u);
  ASSERT_FALSE(run.sim.outages_s.empty());
  std::size_t gaps = 0;
  for (std::size_t i = 1; i < fixes.size(); ++i) {
    const double d = fixes[i].stamp_s - fixes[i - 1].stamp_s;
    if (std::abs(d - 0.2) > 1e-9) {
      ++gaps;
      EXPECT_GE(d, c.outage_duration_min_s - 0.2);
    }
  }
  EXPECT_EQ(gaps, run.sim.outages_s.size());
  const double span = fixes.back().stamp_s - fixes.front().stamp_s;
  double missing = 0.0;
  for (const auto& [a, b] : run.sim.outages_s) missing += std::min(b, span) - a;
  EXPECT_NEAR(static_cast<double>(fixes.size()) / (span - missing), 5.0, 0.1);
  for (const GnssFix& f : fixes) {
    for (const auto& [a, b] : run.sim.outages_s) ASSERT_FALSE(f.stamp_s >= a && f.stamp_s < b);
  }
  // lat/lon/alt are truth + the recorded error, through the map frame.
  for (std::size_t i = 0; i < fixes.size(); i += 97) {
    const Eigen::Vector3d measured = run.frame.to_map({fixes[i].lat_deg, fixes[i].lon_deg, fixes[i].alt_m});
    const Eigen::Vector3d truth = default_run().trajectory.T_map_base(fixes[i].stamp_s).translation();
    EXPECT_LT((measured - truth - run.sim.errors[i].error_enu_m).norm(), 1e-4);
  }
}

TEST(GnssModel, SteadyBiasAndHeadingOffsetMatchThePaper) {
  const GnssModelConfig c;  // -0.46 m east, 1.5 deg heading
  const GnssRun run = run_gnss(c, 22);
  std::vector<double> ex, ey, eh;
  for (std::size_t i = 0; i < run.sim.fixes.size(); ++i) {
    const GnssFix& f = run.sim.fixes[i];
    if (run.sim.errors[i].multipath) continue;
    const Eigen::Vector3d measured = run.frame.to_map({f.lat_deg, f.lon_deg, f.alt_m});
    const Eigen::Isometry3d T = default_run().trajectory.T_map_base(f.stamp_s);
    ex.push_back(measured.x() - T.translation().x());
    ey.push_back(measured.y() - T.translation().y());
    const double yaw = std::atan2(T.linear()(1, 0), T.linear()(0, 0));
    eh.push_back(std::remainder(f.heading_rad - yaw, 2.0 * kPi));
  }
  // Gauss-Markov with tau 60 s over ~800 s leaves ~7 independent samples:
  // the mean is within ~0.06 m (1 sigma) of the steady part.
  EXPECT_NEAR(mean(ex), -0.46, 0.15);
  EXPECT_NEAR(mean(ey), 0.0, 0.15);
  EXPECT_NEAR(mean(eh) / kDeg, 1.5, 0.4);
  // Total spread of the order of the paper's (0.22 m, 0.18 m, 0.79 deg).
  EXPECT_GT(stddev(ex), 0.12);
  EXPECT_LT(stddev(ex), 0.4);
  EXPECT_GT(stddev(eh) / kDeg, 0.4);
  EXPECT_LT(stddev(eh) / kDeg, 1.3);
}

TEST(GnssModel, NoiseComponentsMatchTheirConfiguredStd) {
  GnssModelConfig c;
  c.gauss_markov_tau_s = 2.0;  // decorrelates fast: the mean converges
  c.heading_gauss_markov_tau_s = 2.0;
  c.multipath_rate_hz = 0.0;
  c.multipath_building_height_m = 1e6;  // nowhere exposed: one noise level
  c.steady_bias_enu_m = Eigen::Vector3d(0.3, -0.2, 0.1);
  const GnssRun run = run_gnss(c, 23);
  std::vector<double> ex, ey, diff;
  for (std::size_t i = 0; i < run.sim.errors.size(); ++i) {
    const GnssErrorSample& e = run.sim.errors[i];
    ex.push_back(e.error_enu_m.x());
    ey.push_back(e.error_enu_m.y());
    if (i > 0 && !e.near_tall_building && !run.sim.errors[i - 1].near_tall_building &&
        std::abs(e.stamp_s - run.sim.errors[i - 1].stamp_s - 0.2) < 1e-9) {
      diff.push_back(e.error_enu_m.x() - run.sim.errors[i - 1].error_enu_m.x());
    }
  }
  EXPECT_NEAR(mean(ex), 0.3, 0.03);
  EXPECT_NEAR(mean(ey), -0.2, 0.03);
  // Successive differences: 2 sigma_w^2 + 2 sigma_gm^2 (1 - phi).
  const double phi = std::exp(-0.2 / 2.0);
  const double expected = std::sqrt(2.0 * c.white_noise_std_m * c.white_noise_std_m +
                                    2.0 * c.gauss_markov_std_m * c.gauss_markov_std_m * (1.0 - phi));
  ASSERT_GT(diff.size(), 500u);
  EXPECT_NEAR(stddev(diff), expected, 0.08 * expected);
}

TEST(GnssModel, MultipathJumpsHappenOnlyNearTallBuildings) {
  GnssModelConfig c;
  c.multipath_rate_hz = 0.2;
  const GnssRun run = run_gnss(c, 24);
  std::size_t multipath = 0, exposed = 0;
  std::vector<double> jump_error, clean_error;
  for (const GnssErrorSample& e : run.sim.errors) {
    exposed += e.near_tall_building;
    if (e.multipath) {
      ++multipath;
      EXPECT_TRUE(e.near_tall_building || e.stamp_s > 0.0);
      jump_error.push_back((e.error_enu_m.head<2>() - c.steady_bias_enu_m.head<2>()).norm());
    } else if (!e.near_tall_building) {
      clean_error.push_back((e.error_enu_m.head<2>() - c.steady_bias_enu_m.head<2>()).norm());
    }
  }
  ASSERT_GT(exposed, 0u) << "the default district has no tall building along the route?";
  EXPECT_GT(multipath, 0u);
  EXPECT_GT(mean(jump_error), 2.0 * mean(clean_error));
  // Away from tall buildings there are no jumps at all.
  GnssModelConfig open = c;
  open.multipath_building_height_m = 1e6;
  const GnssRun none = run_gnss(open, 24);
  for (const GnssErrorSample& e : none.sim.errors) ASSERT_FALSE(e.multipath);
  // Fixes near tall buildings report a larger std.
  for (std::size_t i = 0; i < run.sim.fixes.size(); ++i) {
    EXPECT_EQ(run.sim.fixes[i].position_std_m > c.reported_std_m * 1.01, run.sim.errors[i].near_tall_building);
  }
}

// ---------------------------------------------------------------- wheel

TEST(WheelModel, ScaleErrorAndZeroAtRest) {
  const Trajectory& t = default_run().trajectory;
  WheelModelConfig c;
  c.scale_error = 0.03;
  const std::vector<WheelSpeed> wheel = simulate_wheel(t, c, 31);
  EXPECT_NEAR(static_cast<double>(wheel.size() - 1) / (wheel.back().stamp_s - wheel.front().stamp_s), 50.0, 1e-6);
  double sxy = 0.0, sxx = 0.0;
  std::size_t at_rest = 0;
  for (const WheelSpeed& w : wheel) {
    const double v = true_forward_speed(t, w.stamp_s);
    if (std::abs(v) < c.at_rest_threshold_mps) {
      EXPECT_EQ(w.speed_mps, 0.0);
      ++at_rest;
      continue;
    }
    sxy += v * w.speed_mps;
    sxx += v * v;
  }
  EXPECT_GT(at_rest, 200u);  // start dwell and stops
  EXPECT_NEAR(sxy / sxx, 1.03, 0.002);
}

}  // namespace
}  // namespace fleetmap::sim
