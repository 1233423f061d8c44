#include "localizer/voxel_occupancy_grid.hpp"

#include <algorithm>

namespace fleetmap {

VoxelOccupancyGrid VoxelOccupancyGrid::build(const std::vector<VoxelKey>& keys, std::uint64_t max_voxels_per_key) {
  if (keys.empty() || keys.size() >= kNone) return {};
  VoxelKey lo = keys.front(), hi = keys.front();
  for (const VoxelKey& k : keys) {
    if (!k.valid()) return {};
    lo = VoxelKey{std::min(lo.ix, k.ix), std::min(lo.iy, k.iy), std::min(lo.iz, k.iz)};
    hi = VoxelKey{std::max(hi.ix, k.ix), std::max(hi.iy, k.iy), std::max(hi.iz, k.iz)};
  }
  // Each extent is at most 2^21 (VoxelKey's range), so no product overflows.
  const auto extent = [](std::int32_t a, std::int32_t b) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(b) - a + 1);
  };
  const std::uint64_t nx = extent(lo.ix, hi.ix), ny = extent(lo.iy, hi.iy), nz = extent(lo.iz, hi.iz);
  const std::uint64_t limit =
      std::min<std::uint64_t>(max_voxels_per_key, std::uint64_t{1} << 20) * keys.size() + kSlackVoxels;
  if (nx * ny > limit || nx * ny * nz > limit) return {};

  VoxelOccupancyGrid grid;
  grid.min_ = lo;
  grid.nx_ = static_cast<std::uint32_t>(nx);
  grid.ny_ = static_cast<std::uint32_t>(ny);
  grid.nz_ = static_cast<std::uint32_t>(nz);
  grid.words_.resize(static_cast<std::size_t>((nx * ny * nz + 63) / 64));
  const auto bit_of = [&](const VoxelKey& k) {
    return (static_cast<std::uint64_t>(extent(lo.iz, k.iz) - 1) * ny + (extent(lo.iy, k.iy) - 1)) * nx +
           (extent(lo.ix, k.ix) - 1);
  };
  for (const VoxelKey& k : keys) {
    const std::uint64_t bit = bit_of(k);
    Word& w = grid.words_[bit >> 6];
    const std::uint64_t mask = std::uint64_t{1} << (bit & 63);
    if (w.bits & mask) return {};  // a repeated key
    w.bits |= mask;
  }
  std::uint32_t rank = 0;
  for (Word& w : grid.words_) {
    w.rank = rank;
    rank += popcount(w.bits);
  }
  grid.positions_.resize(keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const std::uint64_t bit = bit_of(keys[i]);
    const Word& w = grid.words_[bit >> 6];
    const std::uint64_t mask = std::uint64_t{1} << (bit & 63);
    grid.positions_[w.rank + popcount(w.bits & (mask - 1))] = static_cast<std::uint32_t>(i);
  }
  return grid;
}

}  // namespace fleetmap
