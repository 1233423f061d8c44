// loam_bench: milliseconds per sweep of LOAM feature extraction and
// odometry on the synthetic street run of the tests (16 rings, 0.2 deg,
// 1.5 m/s with turns), on one thread and on all threads.
//
//   loam_bench [sweeps=30]
//
// Prints the median (and max) per stage, the real-time factor against the
// 100 ms sweep period, and, as the in-run baseline, the same run with
// scan-to-scan only (no local map).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <tbb/info.h>
#include <tbb/task_arena.h>

#include "repair/loam_odometry.hpp"
#include "tests/repair/synthetic_lidar_scene.hpp"

namespace {

using namespace fleetmap;

struct Stats {
  double median = 0.0, max = 0.0;
};

Stats stats(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  return {v[v.size() / 2], v.back()};
}

void run(const char* label, const std::vector<LidarScan>& scans, const LoamOdometryConfig& config, int threads,
         double& median_total) {
  tbb::task_arena arena(threads);
  std::vector<double> features, s2s, s2m, total;
  arena.execute([&] {
    auto odometry = LoamOdometry::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), config);
    if (!odometry.ok()) std::exit(1);
    for (const LidarScan& scan : scans) {
      auto r = odometry->process(scan);
      if (!r.ok() || r->first_scan) continue;
      features.push_back(r->features_ms);
      s2s.push_back(r->scan_to_scan_ms);
      s2m.push_back(r->scan_to_map_ms);
      total.push_back(r->total_ms);
    }
  });
  const Stats f = stats(features), a = stats(s2s), m = stats(s2m), t = stats(total);
  median_total = t.median;
  std::printf("%-28s threads=%d  features %6.2f (max %6.2f)  scan-to-scan %6.2f (max %6.2f)  scan-to-map %6.2f (max %6.2f)"
              "  total %6.2f (max %6.2f) ms  real-time factor %.2f\n",
              label, threads, f.median, f.max, a.median, a.max, m.median, m.max, t.median, t.max, 100.0 / t.median);
}

}  // namespace

int main(int argc, char** argv) {
  const int sweeps = argc > 1 ? std::max(3, std::atoi(argv[1])) : 30;
  const testing::Scene scene = testing::make_street_scene();
  const testing::SpinningLidar lidar = testing::SpinningLidar::uniform16();
  const testing::PlanarTrajectory trajectory(1.5, 0.35, 3.0, 0.1 * sweeps + 0.2);
  std::vector<LidarScan> scans;
  std::size_t points = 0;
  for (int k = 0; k < sweeps; ++k) {
    scans.push_back(testing::simulate_sweep(
        scene, lidar, [&](double t) { return trajectory.T_world_lidar(t); }, 0.1 * k, 100u + static_cast<unsigned>(k)));
    points += scans.back().points.size();
  }
  std::printf("loam_bench: %d sweeps, %zu points per sweep on average, median over sweeps 2..%d\n", sweeps,
              points / scans.size(), sweeps);
  LoamOdometryConfig full;
  LoamOdometryConfig scan_to_scan_only;
  scan_to_scan_only.scan_to_map = false;
  const int all = tbb::info::default_concurrency();
  double full_1 = 0.0, s2s_1 = 0.0, full_all = 0.0, s2s_all = 0.0;
  run("baseline: scan-to-scan only", scans, scan_to_scan_only, 1, s2s_1);
  run("full LOAM", scans, full, 1, full_1);
  run("baseline: scan-to-scan only", scans, scan_to_scan_only, all, s2s_all);
  run("full LOAM", scans, full, all, full_all);
  std::printf("full / scan-to-scan-only: %.2fx on 1 thread, %.2fx on %d threads; %d threads vs 1: %.2fx faster\n",
              full_1 / s2s_1, full_all / s2s_all, all, all, full_1 / full_all);
  return 0;
}
