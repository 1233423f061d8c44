// The mismatch monitor overlapped with the next scan's match
// (LocalizerSettings::overlap_mismatch, MismatchHooks): a robot drives past
// a tile the world has changed (hoardings the map lacks), the monitor
// condemns it and the match leaves it out. Run overlapped and in order, the
// localizer must give the same estimates and the same reports, bit for bit:
// the overlapped run matches scans beside the previous judgement and tracks
// again the scan whose settled judgement changed the trusted tiles.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "localizer/background_job.hpp"
#include "localizer/localizer_pipeline.hpp"
#include "tests/localizer/memory_tile_source.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"
#include "tests/localizer/planar_motion.hpp"

namespace fleetmap {
namespace {

struct OverlapRun {
  std::vector<PoseEstimate> estimates;
  std::vector<MismatchReport> reports;
  std::size_t overlapped_scans = 0, retracked_scans = 0;
  MismatchTotals totals;
};

OverlapRun drive_past_the_hoardings(bool overlap) {
  const std::vector<testing::WorldBox> map_world = testing::two_tile_world();
  std::vector<testing::WorldBox> world = map_world;
  world.push_back({{24.0, 2.0, 0.0}, {36.0, 2.3, 3.0}});  // hoardings in tile (1,0) the map lacks
  world.push_back({{22.0, 16.0, 0.0}, {36.0, 16.3, 3.0}});
  testing::MemoryTileSource tiles(testing::sample_world(map_world, 40.0, 3), 20.0);
  auto frame = MapFrame::create(GeoOrigin{48.137, 11.575, 520.0});
  EXPECT_TRUE(frame.ok());

  LocalizerSettings s;
  s.method = LocalizerMethod::kNdtPlusPlusWheel;
  s.T_base_lidar = testing::pose_xyz_yaw(0.0, 0.0, 1.5, 0.0);
  s.ndt.num_threads = 1;  // one thread each: the in-order run is deterministic
  s.mismatch.free_space.num_threads = 1;
  s.window.load_radius_m = 40.0;
  s.window.unload_radius_m = 60.0;
  s.scan.max_range_m = 60.0;
  s.detect_mismatch = true;
  s.overlap_mismatch = overlap;
  // The monitor tests' thresholds for this small scene (tile_mismatch_monitor_test.cpp).
  s.mismatch.suspect_unexplained = 0.04;
  s.mismatch.broken_unexplained = 0.08;
  s.mismatch.suspect_violation = 0.04;
  s.mismatch.broken_violation = 0.08;
  auto loc = Localizer::create(s, *frame, &tiles);
  EXPECT_TRUE(loc.ok()) << loc.status();
  OverlapRun run;
  if (!loc.ok()) return run;
  (*loc)->set_report_sink([&](const MismatchReport& r) { run.reports.push_back(r); });

  // From (8, 10) along +x at 0.6 m/s after a 2 s stop: a re-plan of the
  // window on the way (5 m), the hoardings in view throughout.
  const auto speed = [](double t) { return t < 2.0 ? 0.0 : 0.6; };
  auto motion = testing::generate_planar_motion(
      speed, [](double) { return 0.0; }, 14.0, 0.01);
  testing::NoisyImu imu;
  imu.gyro_density = 5e-4;
  imu.accel_density = 5e-3;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d start(8.0, 10.0, 0.0);
  for (std::size_t i = 0; i < motion.size(); ++i) {
    auto sample = motion[i];
    sample.truth.position_m += start;
    const double t = sample.stamp_s;
    imu.corrupt(sample, 0.01);
    EXPECT_TRUE((*loc)->on_imu({t, sample.gyro_radps, sample.accel_mps2}).ok());
    if (i % 2 == 0) EXPECT_TRUE((*loc)->on_wheel({t, speed(t) + 0.01 * n(rng)}).ok());
    if (i % 20 == 0) {
      Eigen::Vector3d p = sample.truth.position_m;
      p.head<2>() += 0.1 * Eigen::Vector2d(n(rng), n(rng));
      const Wgs84 w = frame->to_wgs84(p);
      const GnssFix fix{t, w.lat_deg, w.lon_deg, w.alt_m, 0.01 * n(rng), true, 0.1, 0.01};
      EXPECT_TRUE((*loc)->on_gnss(fix).ok());
    }
    if (i % 10 == 5) {
      const Eigen::Isometry3d T_map_lidar = sample.truth.T_map_base() * s.T_base_lidar;
      LidarScan scan;
      scan.stamp_s = t;
      for (const Eigen::Vector3f& p : testing::simulate_sweep(world, T_map_lidar)) {
        scan.points.push_back({p.x(), p.y(), p.z(), 0.f, 0, 0.f});
      }
      EXPECT_TRUE((*loc)->on_scan(scan).ok());
      const ScanStageTimes& times = (*loc)->last_scan_stage_times();
      run.overlapped_scans += times.overlapped ? 1 : 0;
      run.retracked_scans += times.retracked ? 1 : 0;
    }
    for (const PoseEstimate& e : (*loc)->take_estimates()) run.estimates.push_back(e);
  }
  (*loc)->finish_mismatch();
  run.totals = (*loc)->mismatch_monitor()->totals();
  return run;
}

TEST(MismatchOverlap, SameEstimatesAndReportsAsInOrder) {
  const OverlapRun in_order = drive_past_the_hoardings(false);
  const OverlapRun overlapped = drive_past_the_hoardings(true);
  // The scene does what the test is about: the tile is condemned while tracking.
  EXPECT_GT(in_order.totals.broken_events, 0u);
  EXPECT_GT(in_order.estimates.size(), 100u);
  EXPECT_EQ(in_order.overlapped_scans, 0u);
  EXPECT_GT(overlapped.overlapped_scans, in_order.estimates.size() / 2);
  EXPECT_GT(overlapped.retracked_scans, 0u);

  ASSERT_EQ(overlapped.estimates.size(), in_order.estimates.size());
  for (std::size_t i = 0; i < in_order.estimates.size(); ++i) {
    const PoseEstimate& a = in_order.estimates[i];
    const PoseEstimate& b = overlapped.estimates[i];
    ASSERT_EQ(a.stamp_s, b.stamp_s) << i;
    EXPECT_EQ(a.position_m, b.position_m) << "estimate " << i << " at t=" << a.stamp_s;
    EXPECT_EQ(a.orientation.coeffs(), b.orientation.coeffs()) << i;
    EXPECT_EQ(a.std_x_m, b.std_x_m) << i;
    EXPECT_EQ(a.status, b.status) << i;
    EXPECT_EQ(a.flags, b.flags) << i;
    EXPECT_EQ(a.ndt_score, b.ndt_score) << i;
  }
  ASSERT_EQ(overlapped.reports.size(), in_order.reports.size());
  for (std::size_t i = 0; i < in_order.reports.size(); ++i) {
    EXPECT_EQ(overlapped.reports[i].report_uid, in_order.reports[i].report_uid) << i;
    EXPECT_EQ(overlapped.reports[i].detail_json, in_order.reports[i].detail_json) << i;
  }
  EXPECT_EQ(overlapped.totals.broken_events, in_order.totals.broken_events);
  EXPECT_EQ(overlapped.totals.windows_judged, in_order.totals.windows_judged);
}

TEST(BackgroundJob, RunsOnceForEachStartAndHandsBackItsWrites) {
  int runs = 0;
  std::vector<int> seen;
  int input = 0;
  {
    BackgroundJob job("test-job", [&] {
      ++runs;
      seen.push_back(input);
    });
    EXPECT_FALSE(job.started());
    job.wait();  // nothing started: returns at once
    for (int k = 1; k <= 50; ++k) {
      input = k;
      job.start();
      EXPECT_TRUE(job.started());
      job.wait();
      EXPECT_FALSE(job.started());
      EXPECT_EQ(runs, k);
    }
    input = 99;
    job.start();  // not waited for: the destructor waits
  }
  EXPECT_EQ(runs, 51);
  ASSERT_EQ(seen.size(), 51u);
  for (int k = 1; k <= 50; ++k) EXPECT_EQ(seen[static_cast<std::size_t>(k - 1)], k);
  EXPECT_EQ(seen.back(), 99);
}

}  // namespace
}  // namespace fleetmap
