// VoxelColumnIndex: constant-time membership of a voxel in one tile's set of
// occupied voxels.
//
// The free-space checker asks, for every voxel a ray passes (3D-DDA,
// Amanatides & Woo 1987) and for the blocks around crossings and hits,
// whether the voxel is occupied. A tile is a square of size x size voxel
// columns; keys sorted as (x, y, z) keep each column's occupied voxels
// contiguous and sorted by z. The index holds one offset per column into
// that order and the z of every occupied voxel (2 bytes each), so a lookup
// is one offset pair and a search among the few occupied voxels of a
// column, instead of a walk down a 16-level occupancy octree.
#pragma once

#include <cstdint>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap {

class VoxelColumnIndex {
 public:
  static constexpr std::uint32_t kNone = ~std::uint32_t{0};

  // Packs a voxel key as the index sorts it: x, then y, then z.
  static constexpr std::uint64_t pack(std::uint16_t x, std::uint16_t y, std::uint16_t z) {
    return (static_cast<std::uint64_t>(x) << 32) | (static_cast<std::uint64_t>(y) << 16) | z;
  }

  VoxelColumnIndex() = default;
  // `sorted_keys` (pack()ed, strictly increasing) must all lie in the
  // columns x in [first_x, first_x + size), y in [first_y, first_y + size);
  // kInvalidArgument otherwise, or for size 0 or above 4096 (a tile of
  // 4096^2 columns would need 64 MiB of offsets).
  static Result<VoxelColumnIndex> build(const std::vector<std::uint64_t>& sorted_keys, std::uint32_t first_x,
                                        std::uint32_t first_y, std::uint32_t size);

  // The position of voxel (x, y, z) in the sorted keys, or kNone when it is
  // not among them (also outside the tile's columns).
  std::uint32_t find(std::uint32_t x, std::uint32_t y, std::uint32_t z) const {
    const std::uint32_t cx = x - first_x_, cy = y - first_y_;  // wraps to large values below the tile
    if (cx >= size_ || cy >= size_) return kNone;
    const std::size_t column = static_cast<std::size_t>(cx) * size_ + cy;
    std::uint32_t lo = column_begin_[column], hi = column_begin_[column + 1];
    // Binary search among the column's z values (sorted, few).
    while (lo < hi) {
      const std::uint32_t mid = lo + (hi - lo) / 2;
      if (z_[mid] < z) {
        lo = mid + 1;
      } else {
        hi = mid;
      }
    }
    return lo < column_begin_[column + 1] && z_[lo] == z ? lo : kNone;
  }

  std::size_t size() const { return z_.size(); }

 private:
  std::uint32_t first_x_ = 0, first_y_ = 0, size_ = 0;
  std::vector<std::uint32_t> column_begin_;  // size^2 + 1 offsets into z_
  std::vector<std::uint16_t> z_;             // z of each occupied voxel, column by column
};

}  // namespace fleetmap
