// TileCloud: the decoded points of one tile.
//
// Points are in metres relative to the tile origin (the tile's minimum x, y
// corner in the map frame; z relative to the map origin's height), so they fit
// float without losing millimetres: a 20 m tile needs ~2e-6 m resolution at
// most. Absolute map-frame coordinates are double and only built by callers
// that know the grid (mapserver/tile_grid.hpp).
#pragma once

#include <cstdint>
#include <vector>

#include "storage/tile_key.hpp"

namespace fleetmap {

struct TilePoint {
  float x_m = 0.0f;
  float y_m = 0.0f;
  float z_m = 0.0f;
  float intensity = 0.0f;  // meaningful only when TileCloud::has_intensity
};

struct TileCloud {
  TileKey key;
  bool has_intensity = false;
  std::vector<TilePoint> points;
};

}  // namespace fleetmap
