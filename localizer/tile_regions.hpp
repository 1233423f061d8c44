// A tile cut into a grid x grid grid of square regions, for the sub-tile
// window test of small damage (TileMismatchSettings::region_grid): which
// region a voxel of the tile lies in, from its column within the tile.
#pragma once

#include <cstdint>

namespace fleetmap {

struct TileRegionGrid {
  std::int32_t grid = 1;             // regions per side
  std::int32_t voxels_per_tile = 1;  // voxel columns per side of the tile

  // Region along one axis of a column local to the tile ([0, voxels_per_tile)).
  std::int32_t cell(std::int32_t local) const { return local * grid / voxels_per_tile; }
  // The first local column of region `c` along an axis (cell(lo(c)) == c).
  std::int32_t lo(std::int32_t c) const { return (c * voxels_per_tile + grid - 1) / grid; }
  // Row-major index of the region holding local column (lx, ly).
  int index(std::int32_t lx, std::int32_t ly) const { return static_cast<int>(cell(lx) + grid * cell(ly)); }
};

// Follows a ray's voxels through the regions of one tile: a region change is
// two compares per voxel (the walk's hot loop), the division only on a change.
class RayRegionTracker {
 public:
  explicit RayRegionTracker(TileRegionGrid grid) : grid_(grid) {}
  // Local column (lx, ly) of the current tile; true when it lies in another
  // region than the previous one (or is the tile's first), region() its bit.
  bool entered_region(std::int32_t lx, std::int32_t ly) {
    if (have_ && static_cast<std::uint32_t>(lx - x_lo_) < static_cast<std::uint32_t>(x_width_) &&
        static_cast<std::uint32_t>(ly - y_lo_) < static_cast<std::uint32_t>(y_width_))
      return false;
    enter(lx, ly);
    return true;
  }
  void reset() { have_ = false; }
  std::uint32_t bit() const { return bit_; }
  int index() const { return index_; }  // row-major, as TileRegionGrid::index

 private:
  // Out of line (rare), so that the test above inlines into the walk.
  __attribute__((noinline)) void enter(std::int32_t lx, std::int32_t ly) {
    const std::int32_t cx = grid_.cell(lx), cy = grid_.cell(ly);
    x_lo_ = grid_.lo(cx);
    x_width_ = grid_.lo(cx + 1) - x_lo_;
    y_lo_ = grid_.lo(cy);
    y_width_ = grid_.lo(cy + 1) - y_lo_;
    index_ = static_cast<int>(cx + grid_.grid * cy);
    bit_ = std::uint32_t{1} << index_;
    have_ = true;
  }

  TileRegionGrid grid_;
  std::int32_t x_lo_ = 0, x_width_ = 0, y_lo_ = 0, y_width_ = 0;
  std::uint32_t bit_ = 0;
  int index_ = 0;
  bool have_ = false;
};

}  // namespace fleetmap
