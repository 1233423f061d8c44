// FreeSpaceChecker's per-tile voxel surfaces: built when a tile loads
// (free_space_tiles.cpp) and walked by the ray checks (free_space_checker.cpp).
#pragma once

#include <octomap/OcTreeKey.h>

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "localizer/free_space_checker.hpp"
#include "localizer/voxel_column_index.hpp"

namespace fleetmap {

constexpr std::int32_t kKeyCenter = 32768;  // OctoMap's tree_max_val at depth 16

inline std::uint64_t pack(const octomap::OcTreeKey& k) { return VoxelColumnIndex::pack(k[0], k[1], k[2]); }

// The map surface inside one occupied voxel: the mean of its points and,
// when they are planar, the plane's normal (zero otherwise).
struct VoxelSurface {
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  bool permeable = false;         // a volume of scatterers (FreeSpaceSettings::volume_*)
  std::uint32_t first_point = 0;  // the voxel's points: TileTree::points_m[first_point, first_point + point_count)
  std::uint32_t point_count = 0;
};

struct FreeSpaceChecker::TileTree {
  // The occupied voxels (keys): what an occupancy octree of the tile's
  // points would answer as occupied, in a constant-time lookup.
  VoxelColumnIndex occupied_index;
  std::size_t occupied = 0;
  std::size_t permeable = 0;
  std::vector<std::uint64_t> keys;         // packed keys of the occupied voxels, sorted
  std::vector<VoxelSurface> surfaces;      // parallel to keys
  std::vector<Eigen::Vector3f> points_m;   // map frame, grouped by voxel
  std::vector<Eigen::Vector2f> columns_m;  // centres of the occupied coverage columns, map frame
  SurveyViewpoints viewpoints;             // where this tile version was seen from, map frame
  // The version's points come from a recording after the survey (a repair,
  // an operator's edit): not what stood in the survey's lines of sight.
  bool later_content = false;
  // The surface of an occupied voxel, or null when the voxel is empty.
  const VoxelSurface* surface(const octomap::OcTreeKey& key) const {
    const std::uint32_t i = occupied_index.find(key[0], key[1], key[2]);
    return i == VoxelColumnIndex::kNone ? nullptr : &surfaces[i];
  }
  // The box of the columns' centres (min > max when there are none):
  // map_horizon skips a tile whose columns cannot reach the sectors asked for.
  Eigen::Vector2f columns_min_m = Eigen::Vector2f::Constant(1.0f);
  Eigen::Vector2f columns_max_m = Eigen::Vector2f::Constant(-1.0f);
};

}  // namespace fleetmap
