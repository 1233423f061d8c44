#include "localizer/map_matching.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>

namespace fleetmap {

Result<std::unique_ptr<MapMatching>> MapMatching::create(TileSource& tiles, const NdtMatcherSettings& ndt,
                                                         const NdtVoxelSettings& voxel, const MapWindowSettings& window,
                                                         bool wait_for_tiles) {
  std::unique_ptr<MapMatching> m(new MapMatching(tiles, wait_for_tiles));
  FLEETMAP_ASSIGN_OR_RETURN(m->matcher_, NdtMatcher::create(ndt));
  FLEETMAP_ASSIGN_OR_RETURN(m->window_, MapTargetManager::create(tiles, voxel, window, Eigen::Vector3d::Zero()));
  return m;
}

std::shared_ptr<const NdtTarget> MapMatching::current_target(const Eigen::Vector3d& position_m, ScanStageTimes& times) {
  return take_target(post_position(position_m, times), times);
}

bool MapMatching::post_position(const Eigen::Vector3d& position_m, ScanStageTimes& times) {
  const auto start = std::chrono::steady_clock::now();
  const bool replanned = window_->request(position_m);
  times.tile_window_s += seconds_since(start);
  return replanned;
}

std::shared_ptr<const NdtTarget> MapMatching::take_target(bool replanned, ScanStageTimes& times) {
  const auto start = std::chrono::steady_clock::now();
  // The listener's per-tile work (the mismatch monitor's) goes on beside the match.
  if (replanned && wait_for_tiles_) window_->wait_target();
  auto target = window_->target();
  times.tile_window_s += seconds_since(start);
  return target;
}

Result<NdtResult> MapMatching::align(const NdtTarget& target, const std::vector<Eigen::Vector3f>& points,
                                     const Eigen::Isometry3d& T_target_sensor_guess, ScanStageTimes& times,
                                     bool fine_only) {
  const auto start = std::chrono::steady_clock::now();
  fine_level_.assign(1, &target);
  auto match = fine_only ? matcher_->align(fine_level_, points, T_target_sensor_guess)
                         : matcher_->align(target, points, T_target_sensor_guess);
  times.match_s += seconds_since(start);
  if (match.ok()) {
    times.match_level_s = match->level_elapsed_s;
    if (fine_only) {
      // Keep the per-level times indexed by the target's levels.
      times.match_level_s = {};
      times.match_level_s[std::min<std::size_t>(target.coarse_levels().size(), times.match_level_s.size() - 1)] =
          match->elapsed_s;
    }
  }
  return match;
}

Result<RelocalizationResult> MapMatching::relocalize(const NdtTarget& target,
                                                     const std::vector<Eigen::Vector3f>& points_sensor,
                                                     const Eigen::Isometry3d& T_base_sensor,
                                                     const Eigen::Isometry3d& rough_T_map_base,
                                                     const RelocalizationSettings& settings, ScanStageTimes& times) {
  const auto start = std::chrono::steady_clock::now();
  auto result = fleetmap::relocalize(*matcher_, target, points_sensor, T_base_sensor, rough_T_map_base, settings);
  times.relocalize_s += seconds_since(start);
  return result;
}

template <typename OnPoint>
void MapMatching::for_each_point_with_tile_state(const std::vector<Eigen::Vector3f>& points,
                                                 const Eigen::Isometry3d& T_map_sensor, OnPoint&& on_point) const {
  // Points of a sweep come in runs over the same tile: look each tile up once per run.
  const double tile_m = tiles_.map().tile_size_m;
  TileKey last{0, 0};
  bool have_last = false;
  TileWindowState state;
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d q = T_map_sensor * p.cast<double>();
    const TileKey key{static_cast<std::int32_t>(std::floor(q.x() / tile_m)),
                      static_cast<std::int32_t>(std::floor(q.y() / tile_m))};
    if (!have_last || !(key == last)) {
      state = window_->tile_state(key);
      last = key;
      have_last = true;
    }
    on_point(p, state);
  }
}

double MapMatching::coverage(const std::vector<Eigen::Vector3f>& points, const Eigen::Isometry3d& T_map_sensor) const {
  if (points.empty() || !(tiles_.map().tile_size_m > 0.0)) return 1.0;
  std::size_t covered = 0;
  for_each_point_with_tile_state(points, T_map_sensor, [&](const Eigen::Vector3f&, const TileWindowState& st) {
    if (st.presence == TileWindowState::Presence::kResident && !st.excluded) ++covered;
  });
  return static_cast<double>(covered) / static_cast<double>(points.size());
}

const std::vector<Eigen::Vector3f>& MapMatching::points_over_trusted_tiles(const std::vector<Eigen::Vector3f>& points,
                                                                           const Eigen::Isometry3d& T_map_sensor,
                                                                           bool exclusion_on) {
  if (!exclusion_on || !(tiles_.map().tile_size_m > 0.0) || !window_->any_tile_excluded()) return points;
  trusted_points_.clear();
  for_each_point_with_tile_state(points, T_map_sensor, [&](const Eigen::Vector3f& p, const TileWindowState& st) {
    if (!st.excluded) trusted_points_.push_back(p);
  });
  return trusted_points_;
}

}  // namespace fleetmap
