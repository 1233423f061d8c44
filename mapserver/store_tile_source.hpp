// StoreTileSource: the TileSource a process uses when it has the TileStore
// itself (the server, tools, the localizer run offline). Each fetch reads the
// published head, verifies and decodes it, and attaches the tile's validity.
// No cache: SQLite's page cache already holds hot tiles, and callers that
// want decoded tiles kept (the localizer's tile cache) keep the shared_ptr.
//
// Thread safety: as safe as the store (TileStore implementations are).
#pragma once

#include <memory>

#include "mapserver/tile_source.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

class StoreTileSource final : public TileSource {
 public:
  // kNotFound if the store has no map `map_name`.
  static Result<std::unique_ptr<StoreTileSource>> open(std::shared_ptr<TileStore> store, const std::string& map_name);

  const MapInfo& map() const override { return map_; }
  Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) override;
  Result<std::vector<TileKey>> keys_in(const TileKeyRange& range) override;

 private:
  StoreTileSource(std::shared_ptr<TileStore> store, MapInfo map) : store_(std::move(store)), map_(std::move(map)) {}
  std::shared_ptr<TileStore> store_;
  MapInfo map_;
};

}  // namespace fleetmap
