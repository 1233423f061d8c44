// End-to-end runs of the localization methods on a synthetic district: a
// seeded scene of ground, walls and boxes served as 20 m tiles, a robot
// driving a circle with a noisy IMU, biased GNSS and a lidar that sees the
// scene points within range. Checks each method against the truth, and that
// a GNSS outage, a missing tile and dropped scans do not end or spoil a run.
#include "localizer/localizer_pipeline.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <set>

#include "localizer/trajectory_evaluation.hpp"
#include "tests/localizer/memory_tile_source.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"
#include "tests/localizer/planar_motion.hpp"

namespace fleetmap {
namespace {

using testing::sample_box;
using testing::sample_rectangle;

std::vector<Eigen::Vector3d> district(unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> pts;
  const double noise = 0.01;
  sample_rectangle(2, 0.0, {-30.0, -30.0}, {30.0, 30.0}, 3600 * 4, noise, rng, pts);  // ground
  std::uniform_real_distribution<double> u(-27.0, 27.0), size(1.0, 4.0), height(1.5, 6.0);
  for (int i = 0; i < 40; ++i) {
    const double x = u(rng), y = u(rng);
    if (std::abs(std::hypot(x, y) - 15.0) < 3.5) continue;  // keep the road free
    const Eigen::Vector3d lo(x, y, 0.0), hi(x + size(rng), y + size(rng), height(rng));
    sample_box(lo, hi, 10.0, noise, rng, pts);
  }
  sample_rectangle(0, 29.0, {-30.0, 0.0}, {30.0, 5.0}, 3000, noise, rng, pts);  // boundary walls
  sample_rectangle(1, 29.0, {0.0, -30.0}, {5.0, 30.0}, 3000, noise, rng, pts);
  sample_rectangle(0, -29.0, {-30.0, 0.0}, {30.0, 5.0}, 3000, noise, rng, pts);
  sample_rectangle(1, -29.0, {0.0, -30.0}, {5.0, 30.0}, 3000, noise, rng, pts);
  return pts;
}

// A plain street along x: flat ground between two plain walls 10 m apart,
// 80 m long, so that from its middle (25 m lidar range) nothing fixes the
// position along it.
std::vector<Eigen::Vector3d> plain_street(unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> pts;
  const double noise = 0.01;
  sample_rectangle(2, 0.0, {-40.0, -5.0}, {40.0, 5.0}, 80 * 10 * 10, noise, rng, pts);
  sample_rectangle(1, -5.0, {0.0, -40.0}, {4.0, 40.0}, 80 * 4 * 10, noise, rng, pts);  // (z, x)
  sample_rectangle(1, 5.0, {0.0, -40.0}, {4.0, 40.0}, 80 * 4 * 10, noise, rng, pts);
  return pts;
}

struct RunOptions {
  LocalizerMethod method = LocalizerMethod::kNdtPlusPlus;
  bool on_plain_street = false;  // drive straight along plain_street() instead of the district's circle
  int ndt_max_iterations = NdtMatcherSettings{}.max_iterations;
  double duration_s = 16.0;
  std::pair<double, double> gnss_outage{-1.0, -1.0};
  std::pair<double, double> scan_drop{-1.0, -1.0};
  std::pair<double, double> blind_scans{-1.0, -1.0};  // scans arrive with no returns
  std::set<TileKey> hidden_tiles;
  // A multipath burst: fixes in [first, second) are off by gnss_jump_m.
  std::pair<double, double> gnss_jump_window{-1.0, -1.0};
  Eigen::Vector2d gnss_jump_m = Eigen::Vector2d::Zero();
  // ndt++'s two defences against such a burst: the χ² gate and the multipath guard.
  double gnss_gate_nis = LocalizerSettings{}.gnss_gate_nis;
  double ndt_fine_only_max_std_m = LocalizerSettings{}.ndt_fine_only_max_std_m;
  GnssMultipathSettings gnss_multipath;
  // One IMU row broken at each of these times (a corrupt line of imu.csv):
  // an accelerometer x of 1e6 m/s², a gyro z of 100 rad/s.
  double corrupt_accel_at_s = -1.0, corrupt_gyro_at_s = -1.0;
  bool imu_gate = true;
};

struct RunResult {
  TrajectoryMetrics metrics;
  std::vector<PoseEstimate> estimates;
  std::vector<ErrorSample> samples;
  int resets = 0;
  ImuGateCounts imu_gate;
};

class HidingSource final : public TileSource {
 public:
  HidingSource(TileSource& inner, std::set<TileKey> hidden) : inner_(inner), hidden_(std::move(hidden)) {}
  const MapInfo& map() const override { return inner_.map(); }
  Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) override {
    if (hidden_.count(key)) return NotFound("hidden");
    return inner_.fetch(key);
  }
  Result<std::vector<TileKey>> keys_in(const TileKeyRange& range) override {
    FLEETMAP_ASSIGN_OR_RETURN(auto keys, inner_.keys_in(range));
    std::vector<TileKey> out;
    for (auto k : keys) {
      if (!hidden_.count(k)) out.push_back(k);
    }
    return out;
  }

 private:
  TileSource& inner_;
  std::set<TileKey> hidden_;
};

RunResult run(const RunOptions& o) {
  static const std::vector<Eigen::Vector3d> district_world = district(5);
  static const std::vector<Eigen::Vector3d> street_world = plain_street(5);
  const std::vector<Eigen::Vector3d>& world = o.on_plain_street ? street_world : district_world;
  testing::MemoryTileSource memory(world, 20.0);
  HidingSource tiles(memory, o.hidden_tiles);
  auto frame = MapFrame::create(GeoOrigin{48.137, 11.575, 520.0});
  EXPECT_TRUE(frame.ok());

  LocalizerSettings s;
  s.method = o.method;
  s.T_base_lidar = testing::pose_xyz_yaw(0.2, 0.0, 1.0, 0.0);
  s.ndt.num_threads = 2;
  s.ndt.max_iterations = o.ndt_max_iterations;
  s.window.load_radius_m = 40.0;
  s.window.unload_radius_m = 60.0;
  s.scan.max_range_m = 25.0;
  s.gnss_gate_nis = o.gnss_gate_nis;
  s.ndt_fine_only_max_std_m = o.ndt_fine_only_max_std_m;
  s.gnss_multipath = o.gnss_multipath;
  s.imu_gate.enabled = o.imu_gate;
  auto loc = Localizer::create(s, *frame, &tiles);
  EXPECT_TRUE(loc.ok()) << loc.status();

  // A circle of radius 15 m around the origin at 1.5 m/s, after a 2 s stop.
  const auto speed = [](double t) { return t < 2.0 ? 0.0 : (t < 4.0 ? 0.75 * (t - 2.0) : 1.5); };
  const auto yaw_rate = [&](double t) { return o.on_plain_street ? 0.0 : speed(t) / 15.0; };
  auto motion = testing::generate_planar_motion(speed, yaw_rate, o.duration_s, 0.01);
  std::vector<PoseStamped> truth;
  testing::NoisyImu imu;
  imu.gyro_density = 5e-4;
  imu.accel_density = 5e-3;
  imu.gyro_bias = {0.001, -0.002, 0.0015};
  imu.accel_bias = {0.02, -0.03, 0.05};
  std::mt19937_64 rng(17);
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector2d gnss_bias(-0.46, 0.2);
  const Eigen::Vector3d start = o.on_plain_street ? Eigen::Vector3d(-10.0, 0.0, 0.0) : Eigen::Vector3d(0.0, -15.0, 0.0);
  for (std::size_t i = 0; i < motion.size(); ++i) {
    auto sample = motion[i];
    sample.truth.position_m += start;
    const double t = sample.stamp_s;
    truth.push_back({t, sample.truth.position_m, sample.truth.q_map_base});
    imu.corrupt(sample, 0.01);
    if (std::abs(t - o.corrupt_accel_at_s) < 0.005) sample.accel_mps2.x() = 1e6;
    if (std::abs(t - o.corrupt_gyro_at_s) < 0.005) sample.gyro_radps.z() = 100.0;
    EXPECT_TRUE((*loc)->on_imu({t, sample.gyro_radps, sample.accel_mps2}).ok());
    if (i % 2 == 0) {
      EXPECT_TRUE((*loc)->on_wheel({t, 1.03 * speed(t) + 0.02 * n(rng)}).ok());
    }
    if (i % 20 == 0 && !(t >= o.gnss_outage.first && t < o.gnss_outage.second)) {
      Eigen::Vector3d p = sample.truth.position_m;
      p.head<2>() += gnss_bias + 0.15 * Eigen::Vector2d(n(rng), n(rng));
      if (t >= o.gnss_jump_window.first && t < o.gnss_jump_window.second) p.head<2>() += o.gnss_jump_m;
      p.z() += 0.3 * n(rng);
      const Wgs84 w = frame->to_wgs84(p);
      GnssFix fix;
      fix.stamp_s = t;
      fix.lat_deg = w.lat_deg;
      fix.lon_deg = w.lon_deg;
      fix.alt_m = w.alt_m;
      fix.heading_rad = yaw_of(sample.truth.q_map_base) + 1.5 * M_PI / 180.0 + 0.005 * n(rng);
      fix.position_std_m = 0.15;
      fix.heading_std_rad = 0.01;
      EXPECT_TRUE((*loc)->on_gnss(fix).ok());
    }
    if (i % 10 == 5 && !(t >= o.scan_drop.first && t < o.scan_drop.second)) {
      const Eigen::Isometry3d T_map_lidar = sample.truth.T_map_base() * s.T_base_lidar;
      const Eigen::Isometry3d T_lidar_map = T_map_lidar.inverse();
      LidarScan scan;
      scan.stamp_s = t;
      const bool blind = t >= o.blind_scans.first && t < o.blind_scans.second;
      for (const auto& p : world) {
        if (blind || (p - T_map_lidar.translation()).squaredNorm() > 25.0 * 25.0) continue;
        const Eigen::Vector3d q = T_lidar_map * p;
        scan.points.push_back({static_cast<float>(q.x() + 0.01 * n(rng)), static_cast<float>(q.y()),
                               static_cast<float>(q.z()), 0.f, 0, 0.f});
      }
      EXPECT_TRUE((*loc)->on_scan(scan).ok());
    }
  }
  RunResult r;
  r.estimates = (*loc)->take_estimates();
  r.resets = (*loc)->resets();
  r.imu_gate = (*loc)->imu_gate_counts();
  EvaluationSettings es;
  es.skip_initial_s = 3.0;
  auto m = evaluate_trajectory(method_name(o.method), r.estimates, truth, es, &r.samples);
  EXPECT_TRUE(m.ok()) << m.status();
  if (m.ok()) r.metrics = *m;
  return r;
}

TEST(LocalizerPipeline, GnssMethodShowsTheReceiverBias) {
  RunOptions o;
  o.method = LocalizerMethod::kGnss;
  const RunResult r = run(o);
  EXPECT_NEAR(r.metrics.x_m.mean, -0.46, 0.06);
  EXPECT_NEAR(r.metrics.y_m.mean, 0.2, 0.06);
  EXPECT_NEAR(r.metrics.yaw_deg.mean, 1.5, 0.1);
  EXPECT_NEAR(r.metrics.x_m.std, 0.15, 0.05);
}

TEST(LocalizerPipeline, NdtPlusPlusStartsFromGnssAndTracksToCentimetres) {
  const RunResult r = run(RunOptions{});
  ASSERT_GT(r.estimates.size(), 100u);
  EXPECT_LT(r.metrics.horizontal_m.rmse, 0.05) << "x " << r.metrics.x_m.mean << " y " << r.metrics.y_m.mean;
  EXPECT_LT(r.metrics.horizontal_m.max_abs, 0.15);
  EXPECT_LT(std::abs(r.metrics.yaw_deg.mean), 0.2);
  EXPECT_LT(r.metrics.yaw_deg.std, 0.2);
  EXPECT_EQ(r.metrics.alarm.divergences, 0);
  EXPECT_GT(r.metrics.status_counts[static_cast<int>(LocalizerStatus::kTracking)], 100u);
}

// Issue 17: one corrupt accelerometer row and one corrupt gyro row of an
// otherwise clean run. Without the IMU gate they throw ndt++ far off (the
// control run checks that they do); with it the run stays within
// centimetres of the clean one, and the two rows are counted and flagged.
TEST(LocalizerPipeline, OneCorruptAccelAndOneGyroRowLeaveNdtPlusPlusOnTrack) {
  RunOptions clean_options;
  clean_options.duration_s = 7.0;
  const RunResult clean = run(clean_options);
  EXPECT_EQ(clean.imu_gate.rejected(), 0u);
  RunOptions corrupt_options = clean_options;
  corrupt_options.corrupt_accel_at_s = 4.5;
  corrupt_options.corrupt_gyro_at_s = 5.5;
  const RunResult corrupt = run(corrupt_options);
  EXPECT_EQ(corrupt.imu_gate.beyond_limits, 2u);
  ASSERT_EQ(corrupt.estimates.size(), clean.estimates.size());
  double max_difference_m = 0.0;
  std::size_t flagged = 0;
  for (std::size_t i = 0; i < clean.estimates.size(); ++i) {
    ASSERT_EQ(corrupt.estimates[i].stamp_s, clean.estimates[i].stamp_s);
    max_difference_m =
        std::max(max_difference_m, (corrupt.estimates[i].position_m - clean.estimates[i].position_m).norm());
    if (corrupt.estimates[i].flags & kFlagImuRejected) ++flagged;
  }
  EXPECT_LT(max_difference_m, 0.03);
  EXPECT_EQ(flagged, 2u);
  std::printf("clean vs corrupt rows: %.4f m apart at most with the gate\n", max_difference_m);

  // The control: the accelerometer row alone, half a second of it.
  corrupt_options.imu_gate = false;
  corrupt_options.duration_s = 5.0;
  const RunResult ungated = run(corrupt_options);
  double ungated_difference_m = 0.0;
  for (std::size_t i = 0; i < std::min(ungated.estimates.size(), clean.estimates.size()); ++i) {
    if (!ungated.estimates[i].position_m.allFinite()) {
      ungated_difference_m = std::numeric_limits<double>::infinity();
      break;
    }
    ungated_difference_m =
        std::max(ungated_difference_m, (ungated.estimates[i].position_m - clean.estimates[i].position_m).norm());
  }
  std::printf("without the gate: %.1f m\n", ungated_difference_m);
  EXPECT_GT(ungated_difference_m, 1.0) << "the corrupt rows no longer matter: the test lost its point";
}

TEST(LocalizerPipeline, NdtPlusPlusWheelEstimatesGnssBiasAndTracks) {
  RunOptions o;
  o.method = LocalizerMethod::kNdtPlusPlusWheel;
  const RunResult r = run(o);
  EXPECT_LT(r.metrics.horizontal_m.rmse, 0.05);
  EXPECT_LT(r.metrics.horizontal_m.max_abs, 0.15);
}

TEST(LocalizerPipeline, NdtPlusTracksWithoutAFilter) {
  RunOptions o;
  o.method = LocalizerMethod::kNdtPlus;
  const RunResult r = run(o);
  EXPECT_LT(r.metrics.horizontal_m.rmse, 0.1);
}

// A 6 s multipath burst 4 m off: NDT+ resets once when GNSS asks (the
// paper's rule), and then holds on to the map instead of searching again on
// every scan while the fix stays off (hysteresis).
TEST(LocalizerPipeline, NdtPlusResetsOnceInAMultipathBurst) {
  RunOptions o;
  o.method = LocalizerMethod::kNdtPlus;
  o.gnss_jump_window = {8.0, 14.0};
  o.gnss_jump_m = Eigen::Vector2d(3.0, -2.6);
  const RunResult r = run(o);
  EXPECT_LE(r.resets, 2);
  EXPECT_LT(r.metrics.horizontal_m.rmse, 0.1);
  std::size_t reset_scans = 0;
  for (const PoseEstimate& e : r.estimates) {
    if (e.stamp_s >= 8.0 && e.stamp_s < 14.0 && e.status == LocalizerStatus::kRelocalized) ++reset_scans;
  }
  EXPECT_LE(reset_scans, 1u);
}

// GNSS gone after the start, 1 s of dropped scans and the tile under the
// start hidden: ndt++ keeps running on IMU and what is left of the map, says
// so in its status and flags, and is back on the map at the end. Recovery
// needs no GNSS: a lost filter searches around its own IMU-propagated pose.
TEST(LocalizerPipeline, SurvivesGnssOutageDroppedScansAndAMissingTile) {
  RunOptions o;
  o.gnss_outage = {6.0, 30.0};  // GNSS gone after the start
  o.scan_drop = {8.0, 9.0};     // 1 s without scans: dead reckoning on the IMU
  o.hidden_tiles = {TileKey{0, -1}};
  const RunResult r = run(o);
  ASSERT_GT(r.estimates.size(), 100u);
  std::size_t outage_flags = 0, gap_flags = 0;
  for (const auto& e : r.estimates) {
    if (e.flags & kFlagGnssOutage) ++outage_flags;
    if (e.flags & kFlagScanGap) ++gap_flags;
  }
  EXPECT_GT(outage_flags, 80u);
  EXPECT_GE(gap_flags, 1u);
  // Recovered after the gap: the last seconds are on the map again.
  std::string tail;
  for (std::size_t i = r.estimates.size() - std::min<std::size_t>(10, r.estimates.size()); i < r.estimates.size();
       ++i) {
    tail += std::string(" ") + status_name(r.estimates[i].status) + "/" + std::to_string(r.estimates[i].flags);
  }
  EXPECT_EQ(r.estimates.back().status, LocalizerStatus::kTracking) << "last statuses/flags:" << tail;
  EXPECT_LT(r.metrics.horizontal_m.max_abs, 0.5);
  EXPECT_LT(r.metrics.horizontal_m.rmse, 0.1);
}

// 8 s of scans with no returns (the map can tell nothing: a broken
// stretch, a blinded lidar). ndt++ learnt the receiver's bias while the map
// held the pose and carries on with the IMU and the bias-corrected GNSS:
// the pose stays within GNSS accuracy. With GNSS gone too it is the IMU's
// drift alone.
TEST(LocalizerPipeline, NdtPlusPlusCarriesOnWithBiasCorrectedGnssWhenTheMapCannotHelp) {
  RunOptions o;
  o.duration_s = 24.0;
  o.blind_scans = {12.0, 20.0};
  auto worst_in_drop = [](const RunResult& r) {
    double worst = 0.0;
    for (const auto& s : r.samples) {
      if (s.stamp_s >= 12.0 && s.stamp_s < 20.0) worst = std::max(worst, s.horizontal_m);
    }
    return worst;
  };
  const RunResult guarded = run(o);
  o.gnss_outage = o.blind_scans;
  const RunResult imu_only = run(o);
  EXPECT_LT(worst_in_drop(guarded), 0.35);
  EXPECT_GT(worst_in_drop(imu_only), 1.5 * worst_in_drop(guarded));
  EXPECT_EQ(guarded.estimates.back().status, LocalizerStatus::kTracking);
}

// A 6 s multipath burst 4 m off while the map holds the pose: ndt++ takes
// the fixes as multipath and neither its pose nor its learnt receiver bias
// follows them. The multipath guard does it alone, with the χ² gate open;
// with both open the burst does pull the pose (so the burst is a test).
TEST(LocalizerPipeline, NdtPlusPlusIgnoresAMultipathBurst) {
  RunOptions o;
  o.gnss_jump_window = {8.0, 14.0};
  o.gnss_jump_m = Eigen::Vector2d(3.0, -2.6);
  const RunResult r = run(o);
  EXPECT_LT(r.metrics.horizontal_m.max_abs, 0.15);
  EXPECT_EQ(r.metrics.alarm.divergences, 0);
  EXPECT_EQ(r.resets, 0);

  // The defences one at a time, with every match coarse to fine: matching
  // from the (pulled, but confident) prediction on the 1 m level alone
  // brings the pose back by itself, so the burst pulls the undefended pose
  // only with the coarse levels on.
  o.ndt_fine_only_max_std_m = 0.0;
  o.gnss_gate_nis = 1e12;
  const RunResult guard_only = run(o);
  EXPECT_LT(guard_only.metrics.horizontal_m.max_abs, 0.15);
  o.gnss_multipath.jump_m = 1e6;
  o.gnss_multipath.max_sigmas = 1e6;
  const RunResult undefended = run(o);
  EXPECT_GT(undefended.metrics.horizontal_m.max_abs, 2.0 * guard_only.metrics.horizontal_m.max_abs);
}

// Along a plain street the match knows the position across it and not
// along it. On the simulator's street its Newton steps crawl along the
// street until they run out of iterations (31-32 of 30 + coarse levels, 4-7
// cm from the prediction); such a match is still used for what it knows
// (sim800s2 left 91 of them unused and raised 5 false alarms), so ndt++
// neither coasts nor raises an alarm there, and along the street it rests
// on the IMU and the bias-corrected fix. The synthetic street converges in
// 5-10 steps, so the crawl is imitated by a cap of 3.
TEST(LocalizerPipeline, NdtPlusPlusUsesItsMatchesOnAPlainStreet) {
  auto unused_share = [](const RunResult& r) {
    int unused = 0, scans = 0;
    for (const PoseEstimate& e : r.estimates) {
      if (e.stamp_s < 3.0 || e.status == LocalizerStatus::kInitializing) continue;
      ++scans;
      if (e.flags & kFlagMatchFailed) ++unused;
    }
    EXPECT_GT(scans, 100);
    return scans == 0 ? 1.0 : static_cast<double>(unused) / scans;
  };
  RunOptions o;
  o.on_plain_street = true;
  for (int cap : {NdtMatcherSettings{}.max_iterations, 3}) {
    o.ndt_max_iterations = cap;
    const RunResult r = run(o);
    EXPECT_LT(unused_share(r), 0.05) << "max_iterations " << cap;
    EXPECT_EQ(r.metrics.alarm.alarms, 0) << "max_iterations " << cap;
    EXPECT_LT(r.metrics.horizontal_m.max_abs, 0.4) << "max_iterations " << cap;
  }
}

TEST(LocalizerPipeline, MapMethodWithoutTilesIsRefused) {
  auto frame = MapFrame::create(GeoOrigin{48.0, 11.0, 500.0});
  ASSERT_TRUE(frame.ok());
  LocalizerSettings s;
  s.method = LocalizerMethod::kNdtPlusPlus;
  EXPECT_EQ(Localizer::create(s, *frame, nullptr).status().code(), StatusCode::kFailedPrecondition);
  s.scan.leaf_size_m = 0.0;
  EXPECT_EQ(Localizer::create(s, *frame, nullptr).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
