// Whether a 2D segment passes through any tile of a sorted key list: the
// tiles it crosses walked in order (Amanatides & Woo's grid traversal, 1987),
// one lookup per tile, no allocation.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <vector>

#include "storage/tile_key.hpp"

namespace fleetmap {

inline bool segment_crosses_any_tile(const Eigen::Vector2d& a_m, const Eigen::Vector2d& b_m, double tile_size_m,
                                     const std::vector<TileKey>& sorted_keys) {
  if (sorted_keys.empty()) return false;
  auto cell = [&](double v) { return static_cast<std::int32_t>(std::floor(v / tile_size_m)); };
  std::int32_t ix = cell(a_m.x()), iy = cell(a_m.y());
  const std::int32_t ex = cell(b_m.x()), ey = cell(b_m.y());
  auto hit = [&] { return std::binary_search(sorted_keys.begin(), sorted_keys.end(), TileKey{ix, iy}); };
  if (hit()) return true;
  const Eigen::Vector2d d = b_m - a_m;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const std::int32_t sx = d.x() > 0.0 ? 1 : -1, sy = d.y() > 0.0 ? 1 : -1;
  double next_x = d.x() != 0.0 ? ((ix + (sx > 0 ? 1 : 0)) * tile_size_m - a_m.x()) / d.x() : kInf;
  double next_y = d.y() != 0.0 ? ((iy + (sy > 0 ? 1 : 0)) * tile_size_m - a_m.y()) / d.y() : kInf;
  const double step_x = d.x() != 0.0 ? tile_size_m / std::abs(d.x()) : kInf;
  const double step_y = d.y() != 0.0 ? tile_size_m / std::abs(d.y()) : kInf;
  // Exactly the tile boundaries between the two end tiles are crossed.
  for (std::int64_t n = std::llabs(static_cast<std::int64_t>(ex) - ix) + std::llabs(static_cast<std::int64_t>(ey) - iy);
       n > 0; --n) {
    if (next_x < next_y) {
      ix += sx;
      next_x += step_x;
    } else {
      iy += sy;
      next_y += step_y;
    }
    if (hit()) return true;
  }
  return false;
}

}  // namespace fleetmap
