// LoamLocalizer on the ray-cast street of the LOAM tests, driven like a
// dataset replay (IMU, GNSS and sweeps in stamp order, each sweep delivered
// when complete): it starts from a GNSS fix, drifts less than 1 % of the
// distance, fits a biased receiver heading away from the GNSS track, ignores
// GNSS after the start, coasts over sweeps it cannot register, and refuses
// malformed input without changing state.
#include "repair/loam_localizer.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/repair/synthetic_lidar_scene.hpp"

namespace fleetmap {
namespace {

using testing::kDeg;

// The localizer tests use the first kSweeps; the scenes are generated for
// the odometry's long run (kLongSweeps, the last test).
constexpr int kSweeps = 42;
constexpr int kLongSweeps = 70;
constexpr double kSweepS = 0.1;

// The street seen from a lidar driving through it, the map frame being the
// scene's frame yawed and shifted (so that a heading of 0 would be wrong).
struct SyntheticRun {
  Eigen::Isometry3d T_map_world = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
  testing::PlanarTrajectory trajectory{1.5, 0.35, 3.0, kLongSweeps * kSweepS + 1.0};
  std::vector<LidarScan> scans;
  std::vector<ImuSample> imu;

  SyntheticRun() {
    T_map_world.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T_map_world.translation() = Eigen::Vector3d(120.0, -45.0, 3.0);
    T_base_lidar.translation() = Eigen::Vector3d(0.25, 0.0, 1.05);
    const testing::Scene scene = testing::make_street_scene();
    const testing::SpinningLidar lidar = testing::SpinningLidar::uniform16();
    for (int k = 0; k < kLongSweeps; ++k) {
      scans.push_back(testing::simulate_sweep(
          scene, lidar, [&](double t) { return trajectory.T_world_lidar(t); }, kSweepS * k,
          500u + static_cast<unsigned>(k)));
    }
    // The IMU at the base's origin (T_base_imu is the identity).
    imu = trajectory.imu(0.0, kLongSweeps * kSweepS + 0.2, 200.0, T_base_lidar.inverse().translation());
  }

  Eigen::Isometry3d T_map_base(double t_s) const {
    return T_map_world * trajectory.T_world_lidar(t_s) * T_base_lidar.inverse();
  }
};

const SyntheticRun& run() {
  static const SyntheticRun r;
  return r;
}

MapFrame test_frame() {
  auto frame = MapFrame::create(GeoOrigin{39.7923, 116.5053, 30.0});
  EXPECT_TRUE(frame.ok());
  return *frame;
}

struct GnssModel {
  double heading_bias_rad = 0.0;
  double position_noise_m = 0.0;
  double jump_after_s = std::numeric_limits<double>::infinity();  // every fix after this is off by jump_m
  Eigen::Vector3d jump_m = Eigen::Vector3d::Zero();
};

GnssFix gnss_fix(const MapFrame& frame, double t_s, const GnssModel& model, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, model.position_noise_m > 0.0 ? model.position_noise_m : 1e-12);
  const Eigen::Isometry3d T = run().T_map_base(t_s);
  Eigen::Vector3d p = T.translation() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  if (t_s > model.jump_after_s) p += model.jump_m;
  const Wgs84 w = frame.to_wgs84(p);
  GnssFix fix;
  fix.stamp_s = t_s;
  fix.lat_deg = w.lat_deg;
  fix.lon_deg = w.lon_deg;
  fix.alt_m = w.alt_m;
  fix.heading_rad = testing::yaw_of(T.linear()) + model.heading_bias_rad;
  fix.position_std_m = 0.05;
  fix.heading_std_rad = 0.01;
  return fix;
}

LoamLocalizerSettings test_settings() {
  LoamLocalizerSettings s;
  s.T_base_lidar = run().T_base_lidar;
  s.T_base_imu = run().T_base_lidar;  // the synthetic IMU sits in the lidar
  s.odometry.features.range_noise_m = 0.01;
  s.heading_alignment_distance_m = 0.0;
  s.threads = 2;
  return s;
}

RingModel test_ring_model() {
  auto model = RingModel::uniform(16, -15.0, 15.0, 0.2);
  EXPECT_TRUE(model.ok());
  return *model;
}

struct Replay {
  std::vector<PoseEstimate> estimates;
  std::vector<Status> scan_results;
};

// Causal replay of sweeps [0, sweeps): before sweep k is delivered (at its
// end), every IMU sample and GNSS fix (5 Hz, when `gnss`) up to then.
// `replace_scan(k, scan)` may substitute a sweep.
template <typename Replace>
Replay replay(LoamLocalizer& loc, int sweeps, const GnssModel* gnss, Replace&& replace_scan) {
  const MapFrame frame = test_frame();
  std::mt19937 rng(7);
  Replay out;
  std::size_t next_imu = 0;
  double next_fix_s = 0.0;
  for (int k = 0; k < sweeps; ++k) {
    const double delivered_s = kSweepS * (k + 1);
    const std::vector<ImuSample>& imu = run().imu;
    // Messages in stamp order: fixes and IMU samples merged.
    while (true) {
      const double imu_t = next_imu < imu.size() ? imu[next_imu].stamp_s : 1e9;
      const double fix_t = gnss ? next_fix_s : 1e9;
      if (std::min(imu_t, fix_t) > delivered_s) break;
      if (fix_t <= imu_t) {
        EXPECT_TRUE(loc.on_gnss(gnss_fix(frame, fix_t, *gnss, rng)).ok());
        next_fix_s += 0.2;
      } else {
        EXPECT_TRUE(loc.on_imu(imu[next_imu++]).ok());
      }
    }
    LidarScan scan = run().scans[static_cast<std::size_t>(k)];
    replace_scan(k, scan);
    out.scan_results.push_back(loc.on_scan(scan));
    for (const PoseEstimate& e : loc.take_estimates()) out.estimates.push_back(e);
  }
  return out;
}

Replay replay(LoamLocalizer& loc, int sweeps, const GnssModel* gnss) {
  return replay(loc, sweeps, gnss, [](int, LidarScan&) {});
}

struct Errors {
  double max_excess_m = -1e9;  // horizontal error minus the 1 % drift allowance
  double max_yaw_deg = 0.0;
  double final_horizontal_m = 0.0;
};

// Errors against the truth, with the drift allowance 1 % of the distance
// travelled so far plus `offset_m`.
Errors score(const std::vector<PoseEstimate>& estimates, double offset_m, std::size_t from = 0) {
  Errors e;
  double distance = 0.0;
  Eigen::Vector3d last = run().T_map_base(estimates.front().stamp_s).translation();
  for (std::size_t i = 0; i < estimates.size(); ++i) {
    const PoseEstimate& est = estimates[i];
    const Eigen::Isometry3d T = run().T_map_base(est.stamp_s);
    distance += (T.translation() - last).norm();
    last = T.translation();
    if (i < from) continue;
    const double h = (est.position_m - T.translation()).head<2>().norm();
    const double yaw = std::abs(std::remainder(
        testing::yaw_of(est.orientation.toRotationMatrix()) - testing::yaw_of(T.linear()), 2.0 * testing::kPi));
    e.max_excess_m = std::max(e.max_excess_m, h - (0.01 * distance + offset_m));
    e.max_yaw_deg = std::max(e.max_yaw_deg, yaw / kDeg);
    e.final_horizontal_m = h;
    if (std::getenv("LOAM_TEST_VERBOSE")) {
      std::printf("  %3zu t=%.1f h=%.3f yaw=%.3f deg status=%s\n", i, est.stamp_s, h, yaw / kDeg, status_name(est.status));
    }
  }
  std::printf("%zu estimates over %.2f m: final horizontal error %.4f m, max excess over 1 %% + %.2f m: %.4f m, "
              "max yaw error %.3f deg\n",
              estimates.size(), distance, e.final_horizontal_m, offset_m, e.max_excess_m, e.max_yaw_deg);
  return e;
}

TEST(LoamLocalizer, StartsFromTheReceiverFixAndDriftsUnderOnePercent) {
  auto loc = LoamLocalizer::create(test_ring_model(), test_settings(), test_frame());
  ASSERT_TRUE(loc.ok()) << loc.status();
  GnssModel gnss;
  // After the start GNSS must not matter: every later fix is 20 m off.
  gnss.jump_after_s = 0.5;
  gnss.jump_m = Eigen::Vector3d(20.0, -20.0, 0.0);
  // Sweep 30 is nearly empty: the odometry cannot register it and coasts.
  const Replay r = replay(**loc, kSweeps, &gnss, [](int k, LidarScan& scan) {
    if (k == 30) scan.points.resize(5);
  });
  ASSERT_EQ(r.estimates.size(), static_cast<std::size_t>(kSweeps)) << "one estimate per sweep from the first fix";
  for (const Status& s : r.scan_results) EXPECT_TRUE(s.ok()) << s;

  // The first estimate is the fix: position and the receiver's heading.
  const PoseEstimate& first = r.estimates.front();
  const Eigen::Isometry3d T0 = run().T_map_base(first.stamp_s);
  EXPECT_LT((first.position_m - T0.translation()).head<2>().norm(), 0.02);
  EXPECT_NEAR(testing::yaw_of(first.orientation.toRotationMatrix()), testing::yaw_of(T0.linear()), 0.2 * kDeg);

  for (std::size_t i = 0; i < r.estimates.size(); ++i) {
    const PoseEstimate& e = r.estimates[i];
    if (i == 30) {
      EXPECT_EQ(e.status, LocalizerStatus::kDeadReckoning);
      EXPECT_NE(e.flags & kFlagMatchFailed, 0u);
    } else {
      EXPECT_EQ(e.status, LocalizerStatus::kTracking) << "estimate " << i;
    }
  }
  const Errors err = score(r.estimates, 0.03);
  EXPECT_LT(err.max_excess_m, 0.0) << "drift above 1 % of the distance";
  EXPECT_LT(err.max_yaw_deg, 0.5);
  // The drift model's std grows with the distance.
  EXPECT_GT(r.estimates.back().std_x_m, r.estimates.front().std_x_m);
  const LoamLocalizerStats& st = (*loc)->stats();
  EXPECT_EQ(st.failed, 1u);
  EXPECT_EQ(st.registered, static_cast<std::size_t>(kSweeps - 1));
  EXPECT_GT(st.distance_m, 5.0);
}

TEST(LoamLocalizer, FitsABiasedReceiverHeadingToTheGnssTrack) {
  LoamLocalizerSettings settings = test_settings();
  settings.heading_alignment_distance_m = 3.0;
  settings.min_alignment_fixes = 10;
  auto loc = LoamLocalizer::create(test_ring_model(), settings, test_frame());
  ASSERT_TRUE(loc.ok()) << loc.status();
  GnssModel gnss;
  gnss.heading_bias_rad = 3.0 * kDeg;
  gnss.position_noise_m = 0.02;
  const Replay r = replay(**loc, kSweeps, &gnss);
  ASSERT_EQ(r.estimates.size(), static_cast<std::size_t>(kSweeps));

  // Provisional (receiver heading, 3 deg off) until the track is long
  // enough, one relocalized output, then tracking.
  std::size_t relocalized_at = 0;
  int relocalized = 0;
  for (std::size_t i = 0; i < r.estimates.size(); ++i) {
    if (r.estimates[i].status == LocalizerStatus::kRelocalized) {
      relocalized_at = i;
      ++relocalized;
    }
  }
  ASSERT_EQ(relocalized, 1);
  ASSERT_GT(relocalized_at, 10u);
  for (std::size_t i = 0; i < relocalized_at; ++i) EXPECT_EQ(r.estimates[i].status, LocalizerStatus::kInitializing);
  for (std::size_t i = relocalized_at + 1; i < r.estimates.size(); ++i) {
    EXPECT_EQ(r.estimates[i].status, LocalizerStatus::kTracking);
  }
  const PoseEstimate& first = r.estimates.front();
  EXPECT_NEAR(testing::yaw_of(first.orientation.toRotationMatrix()) -
                  testing::yaw_of(run().T_map_base(first.stamp_s).linear()),
              3.0 * kDeg, 0.3 * kDeg);
  const LoamLocalizerStats& st = (*loc)->stats();
  EXPECT_TRUE(st.heading_aligned);
  EXPECT_NEAR(st.alignment_yaw_change_rad, -3.0 * kDeg, 0.5 * kDeg);
  EXPECT_LT(st.alignment_rms_m, 0.1);
  const Errors err = score(r.estimates, 0.08, relocalized_at);
  EXPECT_LT(err.max_excess_m, 0.0);
  EXPECT_LT(err.max_yaw_deg, 0.6);
}

TEST(LoamLocalizer, SaysNothingWithoutAFixButRunsTheOdometry) {
  auto loc = LoamLocalizer::create(test_ring_model(), test_settings(), test_frame());
  ASSERT_TRUE(loc.ok());
  const Replay r = replay(**loc, 8, nullptr);
  EXPECT_TRUE(r.estimates.empty());
  EXPECT_FALSE((*loc)->T_map_odom().has_value());
  EXPECT_EQ((*loc)->stats().registered, 8u);
}

TEST(LoamLocalizer, RestartsTheOdometryAfterARunOfFailedSweeps) {
  LoamLocalizerSettings settings = test_settings();
  settings.max_failed_sweeps = 3;
  auto loc = LoamLocalizer::create(test_ring_model(), settings, test_frame());
  ASSERT_TRUE(loc.ok());
  GnssModel gnss;
  const Replay r = replay(**loc, 30, &gnss, [](int k, LidarScan& scan) {
    if (k >= 10 && k < 13) scan.points.clear();
  });
  ASSERT_EQ(r.estimates.size(), 30u);
  for (int k = 10; k < 13; ++k) EXPECT_EQ(r.estimates[static_cast<std::size_t>(k)].status, LocalizerStatus::kDeadReckoning);
  EXPECT_EQ((*loc)->stats().restarts, 1);
  // Coasting 0.3 s at constant velocity and a fresh map: still on track.
  const Errors err = score(r.estimates, 0.1);
  EXPECT_LT(err.max_excess_m, 0.0);
  for (int k = 13; k < 30; ++k) EXPECT_EQ(r.estimates[static_cast<std::size_t>(k)].status, LocalizerStatus::kTracking);
}

TEST(LoamLocalizer, RefusesMalformedInputWithoutChangingState) {
  auto loc = LoamLocalizer::create(test_ring_model(), test_settings(), test_frame());
  ASSERT_TRUE(loc.ok());
  LoamLocalizer& l = **loc;
  const MapFrame frame = test_frame();
  std::mt19937 rng(1);
  ImuSample bad_imu = run().imu[0];
  bad_imu.angular_velocity_radps.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(l.on_imu(bad_imu).code(), StatusCode::kInvalidArgument);
  for (std::size_t i = 0; i < 20; ++i) ASSERT_TRUE(l.on_imu(run().imu[i]).ok());
  EXPECT_EQ(l.on_imu(run().imu[5]).code(), StatusCode::kInvalidArgument) << "imu going back in time";

  GnssFix bad_fix = gnss_fix(frame, 0.0, GnssModel{}, rng);
  bad_fix.lat_deg = 123.0;
  EXPECT_EQ(l.on_gnss(bad_fix).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(l.on_gnss(gnss_fix(frame, 0.0, GnssModel{}, rng)).ok());

  LidarScan wrong_rings = run().scans[0];
  wrong_rings.points[0].ring = 40;  // the sensor has 16
  EXPECT_EQ(l.on_scan(wrong_rings).code(), StatusCode::kInvalidArgument);
  LidarScan nan_stamp = run().scans[0];
  nan_stamp.stamp_s = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(l.on_scan(nan_stamp).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(l.take_estimates().empty());
  EXPECT_EQ(l.stats().sweeps, 0u);

  ASSERT_TRUE(l.on_scan(run().scans[0]).ok());
  EXPECT_EQ(l.take_estimates().size(), 1u);
  EXPECT_EQ(l.on_scan(run().scans[0]).code(), StatusCode::kInvalidArgument) << "the same stamp again";
  EXPECT_TRUE(l.take_estimates().empty());
  EXPECT_EQ(l.stats().sweeps, 1u);

  LoamLocalizerSettings bad = test_settings();
  bad.min_alignment_fixes = 1;
  EXPECT_EQ(LoamLocalizer::create(test_ring_model(), bad, frame).status().code(), StatusCode::kInvalidArgument);
  bad = test_settings();
  bad.T_base_lidar.translation().x() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(LoamLocalizer::create(test_ring_model(), bad, frame).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(LoamLocalizer::create(RingModel(), test_settings(), frame).status().code(), StatusCode::kInvalidArgument)
      << "an empty ring model";
}

}  // namespace
}  // namespace fleetmap

namespace fleetmap {
namespace {

// LoamOdometry alone on the same street for 70 sweeps. This was a known
// bug's reproducer: beyond ~45 sweeps the yaw error doubled every sweep,
// as it did on /work/data/sim800 seconds after the robot moved. The cause
// was not the registration (scan-to-map converged to the true pose every
// sweep) but the chaining of the pose: T_prev_curr = T_prev.inverse() *
// T_curr and T_curr = T_prev * T_prev_curr with Eigen's Isometry inverse (a
// transpose) double a rotation's deviation from SO(3) each sweep, so
// rounding (1e-16) grew to a visible shear (1e-3) after ~45 sweeps. The
// odometry now keeps every chained pose on SE(3) (loam_orthonormalized).
TEST(LoamOdometryLongRun, SeventySweepsKeepYawWithinHalfADegree) {
  for (const bool pass_imu : {true, false}) {
    LoamOdometryConfig config;
    config.features.range_noise_m = 0.01;
    auto odometry = LoamOdometry::create(test_ring_model(), config);
    ASSERT_TRUE(odometry.ok());
    const Eigen::Isometry3d Tw0 = run().trajectory.T_world_lidar(0.0);
    double distance_m = 0.0;
    Eigen::Isometry3d last_truth = Eigen::Isometry3d::Identity();
    Eigen::Isometry3d last_estimate = Eigen::Isometry3d::Identity();
    for (int k = 0; k < kLongSweeps; ++k) {
      const double stamp = kSweepS * k;
      const std::vector<ImuSample> imu =
          pass_imu ? run().trajectory.imu(std::max(0.0, stamp - 0.11), stamp + 0.11, 200.0) : std::vector<ImuSample>{};
      auto r = odometry->process(run().scans[static_cast<std::size_t>(k)], imu);
      ASSERT_TRUE(r.ok()) << "sweep " << k << ": " << r.status();
      const Eigen::Isometry3d truth = Tw0.inverse() * run().trajectory.T_world_lidar(stamp);
      EXPECT_LT(Eigen::AngleAxisd((truth.inverse() * r->T_odom_lidar).linear()).angle(), 0.5 * kDeg)
          << "sweep " << k << (pass_imu ? " with" : " without") << " the gyro";
      distance_m += (truth.translation() - last_truth.translation()).norm();
      last_truth = truth;
      last_estimate = r->T_odom_lidar;
    }
    EXPECT_GT(distance_m, 10.0);
    EXPECT_LT((last_estimate.translation() - last_truth.translation()).norm(), 0.01 * distance_m)
        << (pass_imu ? "with" : "without") << " the gyro";
  }
}

}  // namespace
}  // namespace fleetmap
