#include "mapserver/tile_grid.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

Result<TileGrid> TileGrid::create(double tile_size_m) {
  if (!std::isfinite(tile_size_m) || tile_size_m <= 0.0 || tile_size_m > 10000.0) {
    return InvalidArgument("tile size must be in (0, 10000] m");
  }
  return TileGrid(tile_size_m);
}

std::optional<TileKey> TileGrid::key_of(double x_m, double y_m) const {
  if (!std::isfinite(x_m) || !std::isfinite(y_m)) return std::nullopt;
  const double fx = std::floor(x_m / tile_size_m_);
  const double fy = std::floor(y_m / tile_size_m_);
  const double limit = static_cast<double>(TileKey::kMaxTileIndex);
  if (std::abs(fx) > limit || std::abs(fy) > limit) return std::nullopt;
  return TileKey{static_cast<std::int32_t>(fx), static_cast<std::int32_t>(fy)};
}

Box2d TileGrid::bounds(TileKey key) const {
  return {key.ix * tile_size_m_, key.iy * tile_size_m_, (key.ix + 1) * tile_size_m_, (key.iy + 1) * tile_size_m_};
}

Result<TileKeyRange> TileGrid::key_range(const Box2d& box) const {
  if (!(box.min_x <= box.max_x) || !(box.min_y <= box.max_y)) {
    return InvalidArgument("box must have min <= max and finite bounds");
  }
  const auto lo = key_of(box.min_x, box.min_y);
  const auto hi = key_of(box.max_x, box.max_y);
  if (!lo || !hi) return OutOfRange("box lies outside the representable tile grid");
  return TileKeyRange{*lo, *hi};
}

Result<std::vector<TileKey>> TileGrid::keys_in_box(const Box2d& box, std::size_t max_tiles) const {
  FLEETMAP_ASSIGN_OR_RETURN(const TileKeyRange range, key_range(box));
  const double count = (static_cast<double>(range.max.ix) - range.min.ix + 1.0) *
                       (static_cast<double>(range.max.iy) - range.min.iy + 1.0);
  if (count > static_cast<double>(max_tiles)) {
    return ResourceExhausted("query covers " + std::to_string(static_cast<long long>(count)) +
                             " tiles, more than the limit of " + std::to_string(max_tiles));
  }
  std::vector<TileKey> keys;
  keys.reserve(static_cast<std::size_t>(count));
  for (std::int32_t ix = range.min.ix; ix <= range.max.ix; ++ix) {
    for (std::int32_t iy = range.min.iy; iy <= range.max.iy; ++iy) keys.push_back({ix, iy});
  }
  return keys;
}

Result<std::vector<TileKey>> TileGrid::keys_in_disk(double cx_m, double cy_m, double radius_m,
                                                    std::size_t max_tiles) const {
  if (!std::isfinite(cx_m) || !std::isfinite(cy_m) || !std::isfinite(radius_m) || radius_m < 0.0) {
    return InvalidArgument("disk needs a finite centre and a radius >= 0");
  }
  const Box2d box{cx_m - radius_m, cy_m - radius_m, cx_m + radius_m, cy_m + radius_m};
  FLEETMAP_ASSIGN_OR_RETURN(const TileKeyRange range, key_range(box));
  const double box_count = (static_cast<double>(range.max.ix) - range.min.ix + 1.0) *
                           (static_cast<double>(range.max.iy) - range.min.iy + 1.0);
  // The disk covers about pi/4 of its bounding box; refuse early only when even
  // that lower bound exceeds the limit, then count exactly.
  if (box_count * 0.5 > static_cast<double>(max_tiles)) {
    return ResourceExhausted("disk query covers more than " + std::to_string(max_tiles) + " tiles");
  }
  std::vector<TileKey> keys;
  const double r2 = radius_m * radius_m;
  for (std::int32_t ix = range.min.ix; ix <= range.max.ix; ++ix) {
    for (std::int32_t iy = range.min.iy; iy <= range.max.iy; ++iy) {
      const Box2d b = bounds({ix, iy});
      // Distance from the centre to the nearest point of the tile.
      const double dx = std::max({b.min_x - cx_m, 0.0, cx_m - b.max_x});
      const double dy = std::max({b.min_y - cy_m, 0.0, cy_m - b.max_y});
      if (dx * dx + dy * dy <= r2) {
        if (keys.size() == max_tiles) {
          return ResourceExhausted("disk query covers more than " + std::to_string(max_tiles) + " tiles");
        }
        keys.push_back({ix, iy});
      }
    }
  }
  return keys;
}

}  // namespace fleetmap
