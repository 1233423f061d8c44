// NdtVoxelMap: the NDT target kept per map tile, so a tile arriving or leaving
// the robot's window updates the target instead of re-voxelising every point.
//
// Why per-tile statistics compose exactly: the NDT resolution must divide the
// tile size, so every voxel lies inside one tile (ARCHITECTURE.md, "Tiles").
// A tile's voxels are then final on their own; the target is the union of the
// tiles' voxels. Adding or removing a tile costs that tile's statistics
// (computed once, by compute_tile_voxels, on any thread — typically the tile
// loader, off the matcher's path) plus an O(voxels) re-assembly of the lookup
// table, which is far below one scan match.
//
// Thread safety: every method may be called from any thread. Updates are
// serialised by one mutex and build the new target without blocking readers;
// target() only takes a short lock to copy the shared_ptr<const NdtTarget>
// (Autoware's map_update_module idea: build off-lock, swap the pointer).
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include <Eigen/Core>

#include "localizer/ndt_target.hpp"
#include "localizer/voxel_stats.hpp"
#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"
#include "storage/tile_key.hpp"

namespace fleetmap {

// One coarse level of a tile (settings.coarse_factors[i] times the fine
// resolution), composed from the tile's fine statistics when the tile
// arrives. A coarse factor must divide the tile's voxel count per edge, so
// coarse voxels do not straddle tiles either and the union stays exact.
struct TileVoxelLevel {
  double resolution_m = 0.0;
  std::vector<VoxelStatsEntry> stats;  // composed, sorted by key
  std::vector<NdtVoxel> voxels;        // the usable ones, finalised
};

// The voxel statistics of one tile, in the map frame's voxel grid.
struct TileVoxels {
  TileKey tile;
  double tile_size_m = 0.0;
  NdtVoxelSettings settings;
  std::vector<VoxelStatsEntry> stats;  // every occupied voxel, sorted by key
  std::vector<NdtVoxel> voxels;        // the usable ones, finalised
  std::vector<TileVoxelLevel> coarse;  // one per settings.coarse_factors, coarsest first
};

// Statistics of one tile's points (TileCloud points are relative to the tile
// origin (ix*s, iy*s, 0)), with its coarse levels composed from the fine
// statistics. kInvalidArgument when the resolution or a coarse level does not
// divide the tile size or settings are invalid, kOutOfRange when the tile's
// voxels fall outside VoxelKey's range. Pure function: call it from any thread.
// Non-finite points are skipped; points on the far tile border (float
// rounding) are kept in the tile's last voxel.
Result<std::shared_ptr<const TileVoxels>> compute_tile_voxels(const TileCloud& cloud, double tile_size_m,
                                                              const NdtVoxelSettings& settings);

// The target (with its coarse levels) of a set of tiles, all computed with
// `settings` (kInvalidArgument otherwise). What NdtVoxelMap builds on each
// update; also for callers that match against a subset of the resident tiles
// (e.g. leaving out tiles judged broken) and want the same levels.
Result<std::shared_ptr<const NdtTarget>> target_from_tiles(const std::vector<const TileVoxels*>& tiles,
                                                           const NdtVoxelSettings& settings,
                                                           const Eigen::Vector3d& origin_near_m);

class NdtVoxelMap {
 public:
  // kInvalidArgument for invalid settings or a resolution that does not divide
  // the tile size (to 1e-9 relative).
  static Result<std::unique_ptr<NdtVoxelMap>> create(const NdtVoxelSettings& settings, double tile_size_m,
                                                     const Eigen::Vector3d& origin_near_m);

  const NdtVoxelSettings& settings() const { return settings_; }
  double tile_size_m() const { return tile_size_m_; }

  // One update: tiles to add (replacing any with the same key) and keys to
  // remove, then one new target. Tiles must have been computed with this
  // map's settings and tile size (kInvalidArgument otherwise; nothing changes).
  Status update(const std::vector<std::shared_ptr<const TileVoxels>>& add, const std::vector<TileKey>& remove);
  // Convenience: compute the tile's statistics (on this thread) and add it.
  Status add_tile(const TileCloud& cloud);
  Status remove_tile(TileKey key) { return update({}, {key}); }
  // Moves the target frame near a new position (the robot drove far away).
  Status set_origin(const Eigen::Vector3d& origin_near_m);

  // The current target; never null (empty before the first tile).
  std::shared_ptr<const NdtTarget> target() const;
  std::vector<TileKey> tiles() const;

 private:
  NdtVoxelMap(const NdtVoxelSettings& settings, double tile_size_m, const Eigen::Vector3d& origin_near_m)
      : settings_(settings), tile_size_m_(tile_size_m), origin_near_m_(origin_near_m) {}
  // Requires update_mutex_ held.
  Status rebuild_target();

  const NdtVoxelSettings settings_;
  const double tile_size_m_;

  mutable std::mutex update_mutex_;  // serialises writers; readers never take it
  Eigen::Vector3d origin_near_m_;
  std::map<TileKey, std::shared_ptr<const TileVoxels>> tiles_;

  mutable std::mutex target_mutex_;  // guards only the pointer swap
  std::shared_ptr<const NdtTarget> target_;
};

}  // namespace fleetmap
