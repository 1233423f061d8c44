// The fixture of the mismatch monitor's tests (tile_mismatch_monitor_test.cpp,
// tile_mismatch_blur_test.cpp): a map of boxes in 20 m tiles, the monitor
// over it, and scans of another set of boxes from kSensor.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>
#include <vector>

#include "localizer/tile_mismatch_monitor.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"

namespace fleetmap {

using testing::WorldBox;

constexpr double kTile = 20.0;

// A map (NDT target + octrees) of one set of boxes, and scans of another.
struct Scene {
  std::vector<Eigen::Vector3d> map_points;
  std::shared_ptr<const NdtTarget> target;
  std::unique_ptr<TileMismatchMonitor> monitor;
  std::set<TileKey> tiles;

  explicit Scene(const std::vector<WorldBox>& map_world, TileMismatchSettings settings = {})
      : Scene(testing::sample_world(map_world, 40.0, 3), settings) {}

  // A map of given points (e.g. a survey with some of them displaced).
  Scene(std::vector<Eigen::Vector3d> points, TileMismatchSettings settings) {
    map_points = std::move(points);
    NdtVoxelSettings voxel;
    auto t = NdtTarget::from_points(map_points, voxel, Eigen::Vector3d(20.0, 10.0, 0.0));
    EXPECT_TRUE(t.ok());
    target = *t;
    auto m = TileMismatchMonitor::create(settings, kTile);
    EXPECT_TRUE(m.ok()) << m.status().to_string();
    monitor = std::move(m).value();
    for (const auto& [key, cloud] : testing::cut_tiles(map_points, kTile)) {
      EXPECT_TRUE(monitor->on_tile_loaded(cloud).ok());
      tiles.insert(key);
    }
  }

  TileMapLookup lookup() const {
    return [this](TileKey key) {
      TileMapState s;
      if (tiles.count(key)) {
        s.presence = TileMapState::Presence::kResident;
        s.version = 1;
      }
      return s;
    };
  }

  // One scan of points seen from T at stamp_s, judged against this scene's map.
  Result<MismatchUpdate> observe(const std::vector<Eigen::Vector3f>& sweep, const Eigen::Isometry3d& T,
                                 double stamp_s) {
    MismatchScan scan;
    scan.stamp_s = stamp_s;
    scan.T_map_sensor = T;
    scan.points_sensor = &sweep;
    scan.target = target.get();
    scan.pose_std_m = 0.05;
    return monitor->observe(scan, lookup());
  }

  // Scans of `world` at 10 Hz from `T` for `seconds`, plus one to close the last window.
  std::vector<MismatchReport> run(const std::vector<WorldBox>& world, const Eigen::Isometry3d& T, double seconds,
                                  std::vector<TileKey>* became_broken = nullptr) {
    const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(world, T);
    std::vector<MismatchReport> reports;
    for (double t = 0.05; t < seconds; t += 0.1) {
      auto update = observe(sweep, T, t);
      EXPECT_TRUE(update.ok());
      for (auto& r : update->reports) reports.push_back(r);
      if (became_broken)
        became_broken->insert(became_broken->end(), update->became_broken.begin(), update->became_broken.end());
    }
    for (auto& r : monitor->finish().reports) reports.push_back(r);
    return reports;
  }
};

const Eigen::Isometry3d kSensor = testing::pose_xyz_yaw(18.0, 10.0, 1.5, 0.2);

// Windows of a static world seen from kSensor: one sweep per 0.1 s scan;
// `world_at(window index)` says what the world is during each 0.5 s window.
template <typename WorldAt>
std::vector<MismatchReport> run_windows(Scene& scene, int windows, WorldAt world_at,
                                        std::vector<double>* condemned_at = nullptr) {
  std::vector<MismatchReport> reports;
  for (int k = 0; k < 5 * windows + 1; ++k) {
    const double t = 0.05 + 0.1 * k;
    const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(world_at(k / 5), kSensor);
    auto update = scene.observe(sweep, kSensor, t);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    reports.insert(reports.end(), update->reports.begin(), update->reports.end());
    if (condemned_at && !update->became_broken.empty()) condemned_at->push_back(t);
  }
  return reports;
}

// Drives east along y = 2 m past tile (1,0) scanning `world` (what stands
// today) for `windows` 0.5 s windows; `on_report(detail)` sees the parsed
// detail of every report of that tile. Returns when the tile was condemned.
template <typename OnReport>
std::vector<double> drive_east_past_tile_1_0(Scene& scene, const std::vector<WorldBox>& world, int windows,
                                             OnReport on_report) {
  std::vector<double> condemned_at;
  for (int k = 0; k < 5 * windows + 1; ++k) {
    const Eigen::Isometry3d T = testing::pose_xyz_yaw(21.0 + 0.2 * k, 2.0, 1.5, 1.5707963267948966);
    const double t = 0.05 + 0.1 * k;
    auto update = scene.observe(testing::simulate_sweep(world, T), T, t);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    for (const MismatchReport& r : update->reports) {
      if (r.key == TileKey{1, 0}) on_report(nlohmann::json::parse(r.detail_json));
    }
    for (const TileKey& key : update->became_broken) {
      if (key == TileKey{1, 0}) condemned_at.push_back(t);
    }
  }
  return condemned_at;
}

}  // namespace fleetmap
