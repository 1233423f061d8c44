// MapCatalog: the maps a server knows, each with its frame and grid built once.
//
// A map's georeference and tile size never change after creation, so a map
// found once is cached for the life of the server; a map created later (by an
// import on the same database) is found on its first request.
//
// Thread safety: safe to call from many threads.
#pragma once

#include <memory>
#include <shared_mutex>
#include <string>
#include <unordered_map>

#include "mapserver/map_frame.hpp"
#include "mapserver/tile_grid.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::api {

struct MapContext {
  MapInfo info;
  MapFrame frame;
  TileGrid grid;
};

class MapCatalog {
 public:
  explicit MapCatalog(TileStore& store) : store_(store) {}

  // kNotFound for an unknown map name.
  Result<std::shared_ptr<const MapContext>> find(const std::string& name);

 private:
  TileStore& store_;
  std::shared_mutex mutex_;
  std::unordered_map<std::string, std::shared_ptr<const MapContext>> maps_;
};

}  // namespace fleetmap::api
