// VoxelOccupancyGrid: a dense presence bitmap over the bounding box of a set
// of voxel keys, with the rank of every set bit: an exact index of the set.
//
// NdtTarget's lookups mostly ask for empty voxels (the 27 of a 3x3x3 block
// around a point on a surface are mostly empty), and in a hash table each
// of those is a probe, usually a cache miss. Here one voxel is one bit, so a
// target's box (a tile window at 1 m: about 0.3 bits per byte of cells) stays
// in the cache, an empty voxel costs one bit test, and an occupied one its
// word's rank plus a popcount (a succinct rank directory, as in Jacobson
// 1989, "Space-efficient static trees and graphs") and one read of the key's
// position. Exact by construction: find() returns what a table of the keys
// would.
//
// Bits run x fastest, then y, then z, so a block's x neighbours share a word.
// A box too sparse for the keys (see build) is not built, and the owner keeps
// its own lookup.
#pragma once

#include <cstdint>
#include <vector>

#include "localizer/voxel_key.hpp"

namespace fleetmap {

class VoxelOccupancyGrid {
 public:
  static constexpr std::uint32_t kNone = ~std::uint32_t{0};

  VoxelOccupancyGrid() = default;
  // The grid of `keys` (valid, unique; find() returns a key's position in
  // the list), or an unbuilt grid when the list is empty, holds an invalid
  // or repeated key, or its bounding box has more than
  // max_voxels_per_key * keys.size() + kSlackVoxels voxels (the bits and
  // ranks take a quarter byte a voxel: at most 16 bytes a key at 64, and
  // the positions 4).
  static VoxelOccupancyGrid build(const std::vector<VoxelKey>& keys, std::uint64_t max_voxels_per_key);

  bool built() const { return !words_.empty(); }
  std::size_t size() const { return positions_.size(); }

  // The position in build()'s list of `key`, or kNone when it is not there
  // (or the grid is not built). Any key, valid or not.
  std::uint32_t find(const VoxelKey& key) const {
    // Unsigned differences wrap below the box, so one compare per axis.
    const std::uint32_t x = static_cast<std::uint32_t>(key.ix) - static_cast<std::uint32_t>(min_.ix);
    const std::uint32_t y = static_cast<std::uint32_t>(key.iy) - static_cast<std::uint32_t>(min_.iy);
    const std::uint32_t z = static_cast<std::uint32_t>(key.iz) - static_cast<std::uint32_t>(min_.iz);
    if (x >= nx_ || y >= ny_ || z >= nz_) return kNone;
    const std::uint64_t bit = (static_cast<std::uint64_t>(z) * ny_ + y) * nx_ + x;
    const Word& w = words_[bit >> 6];
    const std::uint64_t mask = std::uint64_t{1} << (bit & 63);
    if (!(w.bits & mask)) return kNone;
    return positions_[w.rank + popcount(w.bits & (mask - 1))];
  }

  static constexpr std::uint64_t kSlackVoxels = std::uint64_t{1} << 16;

 private:
  // 64 voxels and the number of set bits in the words before: a hit reads
  // one 16-byte entry.
  struct Word {
    std::uint64_t bits = 0;
    std::uint32_t rank = 0;
  };
  // Portable (no -mpopcnt in the build): the SWAR bit count.
  static std::uint32_t popcount(std::uint64_t v) {
    v = v - ((v >> 1) & 0x5555555555555555ull);
    v = (v & 0x3333333333333333ull) + ((v >> 2) & 0x3333333333333333ull);
    v = (v + (v >> 4)) & 0x0F0F0F0F0F0F0F0Full;
    return static_cast<std::uint32_t>((v * 0x0101010101010101ull) >> 56);
  }

  VoxelKey min_;
  std::uint32_t nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<Word> words_;
  std::vector<std::uint32_t> positions_;  // of the keys in bit order
};

}  // namespace fleetmap
