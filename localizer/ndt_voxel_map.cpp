#include "localizer/ndt_voxel_map.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include <tbb/parallel_sort.h>

namespace fleetmap {
namespace {

// Voxels per tile edge, or 0 when the resolution does not divide the tile.
std::int64_t voxels_per_tile(double tile_size_m, double resolution_m) {
  const double ratio = tile_size_m / resolution_m;
  const double rounded = std::round(ratio);
  if (rounded < 1.0 || std::abs(ratio - rounded) > 1e-9 * ratio) return 0;
  return static_cast<std::int64_t>(rounded);
}

// Ok when the resolution and every coarse level divide the tile.
Status check_divides_tile(double tile_size_m, const NdtVoxelSettings& settings) {
  const std::int64_t n = voxels_per_tile(tile_size_m, settings.resolution_m);
  if (n == 0) {
    std::ostringstream message;
    message << "NDT resolution " << settings.resolution_m << " m does not divide the tile size " << tile_size_m
            << " m, so voxels would straddle tiles";
    return InvalidArgument(message.str());
  }
  for (const int factor : settings.coarse_factors) {
    if (n % factor != 0) {
      std::ostringstream message;
      message << "NDT coarse level " << factor * settings.resolution_m << " m does not divide the tile size "
              << tile_size_m << " m, so coarse voxels would straddle tiles";
      return InvalidArgument(message.str());
    }
  }
  return Status::Ok();
}

bool same_settings(const NdtVoxelSettings& a, const NdtVoxelSettings& b) {
  return a.resolution_m == b.resolution_m && a.min_points_per_voxel == b.min_points_per_voxel &&
         a.min_eigenvalue_ratio == b.min_eigenvalue_ratio && a.min_variance_m2 == b.min_variance_m2 &&
         a.coarse_factors == b.coarse_factors;
}

}  // namespace

Result<std::shared_ptr<const NdtTarget>> target_from_tiles(const std::vector<const TileVoxels*>& tiles,
                                                           const NdtVoxelSettings& settings,
                                                           const Eigen::Vector3d& origin_near_m) {
  std::vector<NdtTargetLevel> levels(settings.coarse_factors.size() + 1);
  for (std::size_t i = 0; i < settings.coarse_factors.size(); ++i) levels[i].resolution_m = settings.coarse_resolution_m(i);
  levels.back().resolution_m = settings.resolution_m;
  for (auto& level : levels) level.voxel_lists.reserve(tiles.size());
  for (const TileVoxels* tile : tiles) {
    if (!tile) return InvalidArgument("NDT target: null tile");
    if (!same_settings(tile->settings, settings) || tile->coarse.size() != settings.coarse_factors.size()) {
      std::ostringstream message;
      message << "tile " << tile->tile << " was computed with other NDT settings";
      return InvalidArgument(message.str());
    }
    for (std::size_t i = 0; i < tile->coarse.size(); ++i) levels[i].voxel_lists.push_back(&tile->coarse[i].voxels);
    levels.back().voxel_lists.push_back(&tile->voxels);
  }
  return NdtTarget::from_levels(levels, origin_near_m);
}

Result<std::shared_ptr<const TileVoxels>> compute_tile_voxels(const TileCloud& cloud, double tile_size_m,
                                                              const NdtVoxelSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FLEETMAP_RETURN_IF_ERROR(check_divides_tile(tile_size_m, settings));
  const double res = settings.resolution_m;
  const std::int64_t n = voxels_per_tile(tile_size_m, res);
  if (!cloud.key.valid()) return InvalidArgument("tile key outside the valid range");
  const std::int64_t first_ix = static_cast<std::int64_t>(cloud.key.ix) * n;
  const std::int64_t first_iy = static_cast<std::int64_t>(cloud.key.iy) * n;
  if (!VoxelKey::index_valid(first_ix) || !VoxelKey::index_valid(first_ix + n - 1) ||
      !VoxelKey::index_valid(first_iy) || !VoxelKey::index_valid(first_iy + n - 1)) {
    std::ostringstream message;
    message << "tile " << cloud.key << " lies outside the NDT voxel key range at " << res << " m";
    return OutOfRange(message.str());
  }

  // Voxel indices in x, y come from the tile index (integer, exact) plus the
  // voxel within the tile; offsets from the voxel centre use tile-local
  // coordinates, which are small, so nothing far from the origin is rounded.
  const double inv = 1.0 / res;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
  keyed.reserve(cloud.points.size());
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const TilePoint& p = cloud.points[i];
    if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m) || !std::isfinite(p.z_m)) continue;
    const auto lx = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(static_cast<double>(p.x_m) * inv)), 0, n - 1);
    const auto ly = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(static_cast<double>(p.y_m) * inv)), 0, n - 1);
    const double fz = std::floor(static_cast<double>(p.z_m) * inv);
    if (!VoxelKey::index_valid(static_cast<std::int64_t>(fz))) continue;
    const VoxelKey key{static_cast<std::int32_t>(first_ix + lx), static_cast<std::int32_t>(first_iy + ly),
                       static_cast<std::int32_t>(fz)};
    keyed.emplace_back(key.packed(), static_cast<std::uint32_t>(i));
  }
  tbb::parallel_sort(keyed.begin(), keyed.end());

  auto tile = std::make_shared<TileVoxels>();
  tile->tile = cloud.key;
  tile->tile_size_m = tile_size_m;
  tile->settings = settings;
  for (std::size_t begin = 0; begin < keyed.size();) {
    VoxelStatsEntry entry;
    entry.key = VoxelKey::unpack(keyed[begin].first);
    const Eigen::Vector3d center_local((entry.key.ix - first_ix + 0.5) * res, (entry.key.iy - first_iy + 0.5) * res,
                                       (entry.key.iz + 0.5) * res);
    std::size_t end = begin;
    while (end < keyed.size() && keyed[end].first == keyed[begin].first) {
      const TilePoint& p = cloud.points[keyed[end].second];
      entry.stats.add(Eigen::Vector3d(p.x_m, p.y_m, p.z_m) - center_local);
      ++end;
    }
    tile->stats.push_back(entry);
    begin = end;
  }
  tile->voxels = finalize_voxels(tile->stats, settings);
  // Coarse levels from the fine statistics (no pass over the points): the
  // tile loader pays for them once, when the tile arrives.
  for (std::size_t i = 0; i < settings.coarse_factors.size(); ++i) {
    TileVoxelLevel level;
    level.resolution_m = settings.coarse_resolution_m(i);
    FLEETMAP_ASSIGN_OR_RETURN(level.stats, compose_voxel_stats(tile->stats, res, settings.coarse_factors[i]));
    level.voxels = finalize_voxels(level.stats, settings.coarse_level(i));
    tile->coarse.push_back(std::move(level));
  }
  return std::shared_ptr<const TileVoxels>(std::move(tile));
}

Result<std::unique_ptr<NdtVoxelMap>> NdtVoxelMap::create(const NdtVoxelSettings& settings, double tile_size_m,
                                                         const Eigen::Vector3d& origin_near_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!(tile_size_m > 0.0) || !std::isfinite(tile_size_m)) return InvalidArgument("tile size must be positive");
  FLEETMAP_RETURN_IF_ERROR(check_divides_tile(tile_size_m, settings));
  std::unique_ptr<NdtVoxelMap> map(new NdtVoxelMap(settings, tile_size_m, origin_near_m));
  std::lock_guard<std::mutex> lock(map->update_mutex_);
  FLEETMAP_RETURN_IF_ERROR(map->rebuild_target());
  return map;
}

Status NdtVoxelMap::update(const std::vector<std::shared_ptr<const TileVoxels>>& add,
                           const std::vector<TileKey>& remove) {
  for (const auto& tile : add) {
    if (!tile) return InvalidArgument("NdtVoxelMap::update: null tile");
    if (tile->tile_size_m != tile_size_m_ || !same_settings(tile->settings, settings_)) {
      std::ostringstream message;
      message << "tile " << tile->tile << " was computed with other NDT settings or tile size";
      return InvalidArgument(message.str());
    }
  }
  std::lock_guard<std::mutex> lock(update_mutex_);
  const auto previous = tiles_;
  for (const TileKey& key : remove) tiles_.erase(key);
  for (const auto& tile : add) tiles_[tile->tile] = tile;
  Status status = rebuild_target();
  if (!status.ok()) tiles_ = previous;  // all or nothing
  return status;
}

Status NdtVoxelMap::add_tile(const TileCloud& cloud) {
  FLEETMAP_ASSIGN_OR_RETURN(auto tile, compute_tile_voxels(cloud, tile_size_m_, settings_));
  return update({tile}, {});
}

Status NdtVoxelMap::set_origin(const Eigen::Vector3d& origin_near_m) {
  std::lock_guard<std::mutex> lock(update_mutex_);
  const Eigen::Vector3d previous = origin_near_m_;
  origin_near_m_ = origin_near_m;
  Status status = rebuild_target();
  if (!status.ok()) origin_near_m_ = previous;
  return status;
}

Status NdtVoxelMap::rebuild_target() {
  std::vector<const TileVoxels*> tiles;
  tiles.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) tiles.push_back(tile.get());
  // Built while readers keep using the old target; only the swap is locked.
  FLEETMAP_ASSIGN_OR_RETURN(auto target, target_from_tiles(tiles, settings_, origin_near_m_));
  std::lock_guard<std::mutex> lock(target_mutex_);
  target_ = std::move(target);
  return Status::Ok();
}

std::shared_ptr<const NdtTarget> NdtVoxelMap::target() const {
  std::lock_guard<std::mutex> lock(target_mutex_);
  return target_;
}

std::vector<TileKey> NdtVoxelMap::tiles() const {
  std::lock_guard<std::mutex> lock(update_mutex_);
  std::vector<TileKey> keys;
  keys.reserve(tiles_.size());
  for (const auto& entry : tiles_) keys.push_back(entry.first);
  return keys;
}

}  // namespace fleetmap
