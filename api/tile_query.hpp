// Spatial tile queries, answered from the store's key index: the query's key
// range goes to TileStore::list_heads (an indexed range scan over existing
// tiles), and only then is the exact shape applied (TileGrid::keys_in_disk).
// Cost grows with the tiles that exist near the query, never with the map.
#pragma once

#include <cstddef>
#include <vector>

#include "api/map_catalog.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::api {

struct TileQueryLimits {
  double max_radius_m = 2000.0;
  std::size_t max_tiles = 2500;  // per query, counted over the query's grid cells
};

// Heads of the tiles intersecting the disk of `radius_m` around map-frame (x, y).
Result<std::vector<TileVersionInfo>> heads_in_disk(TileStore& store, const MapContext& map, double x_m, double y_m,
                                                   double radius_m, const TileQueryLimits& limits);
// Heads of the tiles intersecting a map-frame box.
Result<std::vector<TileVersionInfo>> heads_in_box(TileStore& store, const MapContext& map, const Box2d& box,
                                                  const TileQueryLimits& limits);

}  // namespace fleetmap::api
