#include "storage/store_transfer.hpp"

#include "storage/open_store.hpp"

namespace fleetmap {

Result<std::unique_ptr<StoreTransfer>> open_store_transfer(const std::string& uri) {
  FLEETMAP_ASSIGN_OR_RETURN(const StoreLocation location, parse_store_uri(uri));
  if (!location.postgresql) return open_sqlite_transfer(location.target);
  PostgresStoreOptions options;
  options.uri = location.target;
  return open_postgres_transfer(options);
}

}  // namespace fleetmap
