#include "api/map_catalog.hpp"

#include <mutex>

namespace fleetmap::api {

Result<std::shared_ptr<const MapContext>> MapCatalog::find(const std::string& name) {
  {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    const auto it = maps_.find(name);
    if (it != maps_.end()) return it->second;
  }
  FLEETMAP_ASSIGN_OR_RETURN(MapInfo info, store_.map_info(name));
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(info.origin));
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(info.tile_size_m));
  auto context = std::make_shared<const MapContext>(MapContext{std::move(info), std::move(frame), grid});
  std::unique_lock<std::shared_mutex> lock(mutex_);
  return maps_.emplace(name, std::move(context)).first->second;
}

}  // namespace fleetmap::api
