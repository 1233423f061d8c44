// TileSource: how the localizer (and anything else that reads a map) gets
// tiles, without knowing where they come from. Implemented by a store-backed
// source (mapserver/store_tile_source.hpp) and by the HTTP client with its
// tile cache (api/). tools/ wires the one in use.
//
// Thread safety: implementations are safe to call from many threads at once.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

struct LoadedTile {
  TileVersionInfo info;                 // which version this is (content_hash = ETag)
  TileCloud cloud;                      // decoded points, relative to the tile origin
  std::optional<TileValidity> validity; // absent when the tile was never scored
};

class TileSource {
 public:
  virtual ~TileSource() = default;

  virtual const MapInfo& map() const = 0;
  // The published head of a tile; kNotFound when the map has no such tile,
  // kUnavailable when the source cannot be reached and nothing is cached.
  virtual Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) = 0;
  // Keys of the tiles that exist inside `range`.
  virtual Result<std::vector<TileKey>> keys_in(const TileKeyRange& range) = 0;
};

}  // namespace fleetmap
