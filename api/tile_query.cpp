#include "api/tile_query.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap::api {
namespace {

// The grid's kResourceExhausted ("too many tiles") is the caller's query being
// too wide, a 400 rather than the 413 a too-large body gets.
Status as_query_error(const Status& status) {
  if (status.code() == StatusCode::kResourceExhausted) return InvalidArgument(status.message());
  return status;
}

}  // namespace

Result<std::vector<TileVersionInfo>> heads_in_disk(TileStore& store, const MapContext& map, double x_m, double y_m,
                                                   double radius_m, const TileQueryLimits& limits) {
  if (!std::isfinite(radius_m) || radius_m < 0.0) return InvalidArgument("radius_m must be a finite number >= 0");
  if (radius_m > limits.max_radius_m) {
    return InvalidArgument("radius_m " + std::to_string(radius_m) + " exceeds the limit of " +
                           std::to_string(limits.max_radius_m) + " m");
  }
  auto keys = map.grid.keys_in_disk(x_m, y_m, radius_m, limits.max_tiles);
  if (!keys.ok()) return as_query_error(keys.status());
  if (keys->empty()) return std::vector<TileVersionInfo>{};
  // keys_in_disk yields keys in (ix, iy) order, which is TileKey's operator<.
  const TileKeyRange range{keys->front(), keys->back()};
  TileKeyRange bounding{range.min, range.max};
  for (const TileKey& k : *keys) {
    bounding.min.iy = std::min(bounding.min.iy, k.iy);
    bounding.max.iy = std::max(bounding.max.iy, k.iy);
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileVersionInfo> heads, store.list_heads(map.info.id, bounding));
  heads.erase(std::remove_if(heads.begin(), heads.end(),
                             [&](const TileVersionInfo& h) {
                               return !std::binary_search(keys->begin(), keys->end(), h.key);
                             }),
              heads.end());
  return heads;
}

Result<std::vector<TileVersionInfo>> heads_in_box(TileStore& store, const MapContext& map, const Box2d& box,
                                                  const TileQueryLimits& limits) {
  for (const double v : {box.min_x, box.min_y, box.max_x, box.max_y}) {
    if (!std::isfinite(v)) return InvalidArgument("box bounds must be finite");
  }
  if (box.max_x - box.min_x > 2.0 * limits.max_radius_m || box.max_y - box.min_y > 2.0 * limits.max_radius_m) {
    return InvalidArgument("box sides must not exceed " + std::to_string(2.0 * limits.max_radius_m) + " m");
  }
  auto keys = map.grid.keys_in_box(box, limits.max_tiles);
  if (!keys.ok()) return as_query_error(keys.status());
  FLEETMAP_ASSIGN_OR_RETURN(const TileKeyRange range, map.grid.key_range(box));
  return store.list_heads(map.info.id, range);
}

}  // namespace fleetmap::api
