// FreeSpaceChecker::voxel_context: what the survey's map holds in and around
// one voxel, for callers that judge a violation by its surroundings (the
// violated-places test, tile_mismatch_window.cpp).
#include "localizer/free_space_checker.hpp"
#include "localizer/free_space_tile_tree.hpp"
#include "localizer/tile_regions.hpp"

namespace fleetmap {
namespace {

std::int32_t floor_div_key(std::int32_t a, std::int32_t b) {
  const std::int32_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

}  // namespace

int FreeSpaceChecker::region_of(std::uint64_t packed_key) const {
  if (settings_.region_grid <= 1) return 0;
  const std::int32_t x = static_cast<std::int32_t>((packed_key >> 32) & 0xffff) - kKeyCenter;
  const std::int32_t y = static_cast<std::int32_t>((packed_key >> 16) & 0xffff) - kKeyCenter;
  const std::int32_t lx = x - floor_div_key(x, voxels_per_tile_) * voxels_per_tile_;
  const std::int32_t ly = y - floor_div_key(y, voxels_per_tile_) * voxels_per_tile_;
  return TileRegionGrid{settings_.region_grid, voxels_per_tile_}.index(lx, ly);
}

FreeSpaceChecker::VoxelContext FreeSpaceChecker::voxel_context(std::uint64_t packed_key, int radius_voxels) const {
  VoxelContext c;
  const int kx = static_cast<int>((packed_key >> 32) & 0xffff), ky = static_cast<int>((packed_key >> 16) & 0xffff),
            kz = static_cast<int>(packed_key & 0xffff);
  std::lock_guard<std::mutex> lock(mutex_);
  // The last tile looked up is kept: a block rarely spans two tiles.
  TileKey last{0, 0};
  const TileTree* tree = nullptr;
  bool have = false;
  for (int dx = -radius_voxels; dx <= radius_voxels; ++dx) {
    for (int dy = -radius_voxels; dy <= radius_voxels; ++dy) {
      const int x = kx + dx, y = ky + dy;
      if (x < 0 || y < 0 || x > 65535 || y > 65535) continue;
      const TileKey tile{floor_div_key(x - kKeyCenter, voxels_per_tile_),
                         floor_div_key(y - kKeyCenter, voxels_per_tile_)};
      if (!have || !(tile == last)) {
        const auto it = tiles_.find(tile);
        tree = it == tiles_.end() ? nullptr : it->second.get();
        last = tile;
        have = true;
      }
      if (!tree) continue;
      for (int dz = -radius_voxels; dz <= radius_voxels; ++dz) {
        const int z = kz + dz;
        if (z < 0 || z > 65535) continue;
        const VoxelSurface* s = tree->surface(octomap::OcTreeKey(
            static_cast<octomap::key_type>(x), static_cast<octomap::key_type>(y), static_cast<octomap::key_type>(z)));
        if (!s) continue;
        if (dx == 0 && dy == 0 && dz == 0) {
          c.points = s->point_count;
          c.planar = s->normal.squaredNorm() > 0.5f;
          continue;
        }
        ++c.occupied;
        if (s->permeable) ++c.permeable;
      }
    }
  }
  return c;
}

}  // namespace fleetmap
