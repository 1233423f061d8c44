// VoxelColumnIndex: constant-time membership of a voxel in one tile's set of
// occupied voxels.
//
// The free-space checker asks, for every voxel a ray passes (3D-DDA,
// Amanatides & Woo 1987) and for the blocks around crossings and hits,
// whether the voxel is occupied. A tile is a square of size x size voxel
// columns; keys sorted as (x, y, z) keep each column's occupied voxels
// contiguous and sorted by z. The index holds one offset per column into
// that order with the lowest and highest z of the column's occupied voxels
// (8 bytes a column), and the z of every occupied voxel (2 bytes each), so a
// lookup is one column entry, which settles most voxels a ray passes (above
// the ground, in an empty column), and otherwise a search among the few
// occupied voxels of the column, instead of a walk down a 16-level
// occupancy octree.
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
    const Column* c = column_in_range(x, y, z, z);
    if (!c) return kNone;
    const std::uint32_t i = first_at_or_above(*c, z);
    return i < c[1].begin && z_[i] == z ? i : kNone;
  }

  // Whether column (x, y) holds an occupied voxel with z in [z_lo, z_hi]:
  // one search where find() would take one per z.
  bool any_in_column(std::uint32_t x, std::uint32_t y, std::uint32_t z_lo, std::uint32_t z_hi) const {
    const Column* c = column_in_range(x, y, z_lo, z_hi);
    if (!c) return false;
    const std::uint32_t i = first_at_or_above(*c, z_lo);
    return i < c[1].begin && z_[i] <= z_hi;
  }

  std::size_t size() const { return z_.size(); }

 private:
  // A column's occupied voxels: z_[begin, next column's begin), z in
  // [z_min, z_max] (z_min > z_max when there are none).
  struct Column {
    std::uint32_t begin = 0;
    std::uint16_t z_min = 1, z_max = 0;
  };
  // Column (x, y) when it lies in the tile and [z_lo, z_hi] meets its z
  // range, else null.
  const Column* column_in_range(std::uint32_t x, std::uint32_t y, std::uint32_t z_lo, std::uint32_t z_hi) const {
    const std::uint32_t cx = x - first_x_, cy = y - first_y_;  // wraps to large values below the tile
    if (cx >= size_ || cy >= size_) return nullptr;
    const Column* c = &columns_[static_cast<std::size_t>(cx) * size_ + cy];
    return z_hi < c->z_min || z_lo > c->z_max ? nullptr : c;
  }
  // The first of the column's voxels with z at or above `z` (binary search
  // among its z values, sorted and few); the column's end when none is.
  std::uint32_t first_at_or_above(const Column& c, std::uint32_t z) const {
    std::uint32_t lo = c.begin, hi = (&c)[1].begin;
    while (lo < hi) {
      const std::uint32_t mid = lo + (hi - lo) / 2;
      if (z_[mid] < z) {
        lo = mid + 1;
      } else {
        hi = mid;
      }
    }
    return lo;
  }

  std::uint32_t first_x_ = 0, first_y_ = 0, size_ = 0;
  std::vector<Column> columns_;   // size^2, column x * size + y, then one past the last
  std::vector<std::uint16_t> z_;  // z of each occupied voxel, column by column
};

}  // namespace fleetmap
