// TileGrid: the square tiling of a map frame (no tiling in z).
//
// Tile (ix, iy) covers x in [ix*s, (ix+1)*s) and y in [iy*s, (iy+1)*s) for the
// tile size s. Coordinates whose key would leave TileKey's valid range are
// refused (std::nullopt), never wrapped.
#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "storage/status.hpp"
#include "storage/tile_key.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

struct Box2d {
  double min_x = 0.0, min_y = 0.0, max_x = 0.0, max_y = 0.0;
  bool contains(double x, double y) const { return x >= min_x && x < max_x && y >= min_y && y < max_y; }
};

class TileGrid {
 public:
  // Tile sizes are limited to (0, 10 km]; kInvalidArgument otherwise.
  static Result<TileGrid> create(double tile_size_m);

  double tile_size_m() const { return tile_size_m_; }

  std::optional<TileKey> key_of(double x_m, double y_m) const;
  Box2d bounds(TileKey key) const;
  Eigen::Vector3d origin(TileKey key) const { return {key.ix * tile_size_m_, key.iy * tile_size_m_, 0.0}; }

  // Keys of every tile intersecting the closed box / disk; kOutOfRange if any
  // part of the query lies outside the representable grid, kResourceExhausted
  // if more than `max_tiles` would be returned.
  Result<std::vector<TileKey>> keys_in_box(const Box2d& box, std::size_t max_tiles) const;
  Result<std::vector<TileKey>> keys_in_disk(double cx_m, double cy_m, double radius_m,
                                            std::size_t max_tiles) const;
  Result<TileKeyRange> key_range(const Box2d& box) const;

 private:
  explicit TileGrid(double tile_size_m) : tile_size_m_(tile_size_m) {}
  double tile_size_m_;
};

}  // namespace fleetmap
