// open_store: the one place that turns a store URI into a TileStore, so
// callers (tools, the server) never name a backend.
//
//   /path/to/map.db or sqlite:/path/to/map.db   -> SqliteTileStore
//   postgresql://user@host/db (or postgres://)  -> PostgresTileStore (any libpq URI;
//                                                  a schema via options=-csearch_path%3DNAME)
#pragma once

#include <memory>
#include <string>

#include "storage/tile_store.hpp"

namespace fleetmap {

Result<std::unique_ptr<TileStore>> open_store(const std::string& uri);

// What a store URI names: a libpq connection string, or an SQLite file path.
struct StoreLocation {
  bool postgresql = false;
  std::string target;  // the whole URI for PostgreSQL, the file path for SQLite
};
Result<StoreLocation> parse_store_uri(const std::string& uri);

}  // namespace fleetmap
