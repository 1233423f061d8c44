#include "storage/open_store.hpp"

#include "storage/postgres_tile_store.hpp"
#include "storage/sqlite_tile_store.hpp"

namespace fleetmap {
namespace {

bool starts_with(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

Result<StoreLocation> parse_store_uri(const std::string& uri) {
  if (uri.empty()) return InvalidArgument("empty store URI (give a file path, sqlite:PATH or postgresql://...)");
  // libpq reads the whole URI (host, port, sslmode, options=-csearch_path=...).
  if (starts_with(uri, "postgresql://") || starts_with(uri, "postgres://")) return StoreLocation{true, uri};
  std::string path = uri;
  if (starts_with(uri, "sqlite:")) {
    path = uri.substr(7);
    if (starts_with(path, "//")) path = path.substr(2);  // sqlite:///abs/path as well as sqlite:/abs/path
  } else if (uri.find("://") != std::string::npos) {
    return InvalidArgument("unsupported store URI scheme in '" + uri +
                           "' (sqlite:PATH, a file path or postgresql://...)");
  }
  if (path.empty()) return InvalidArgument("store URI '" + uri + "' names no file");
  return StoreLocation{false, path};
}

Result<std::unique_ptr<TileStore>> open_store(const std::string& uri) {
  FLEETMAP_ASSIGN_OR_RETURN(const StoreLocation location, parse_store_uri(uri));
  if (location.postgresql) {
    PostgresStoreOptions options;
    options.uri = location.target;
    auto store = PostgresTileStore::open(options);
    if (!store.ok()) return store.status();
    return std::unique_ptr<TileStore>(std::move(store).value());
  }
  SqliteStoreOptions options;
  options.path = location.target;
  auto store = SqliteTileStore::open(options);
  if (!store.ok()) return store.status();
  return std::unique_ptr<TileStore>(std::move(store).value());
}

}  // namespace fleetmap
