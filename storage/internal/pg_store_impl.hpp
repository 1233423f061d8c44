// The PostgreSQL tile store's connection pool and the row helpers its member
// functions share. The store's members are split by concern:
// postgres_tile_store.cpp (open, maps, commits), postgres_tile_store_reads.cpp,
// postgres_tile_store_records.cpp (validity, reports, fusion backlog, tokens).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "storage/internal/pg_connection.hpp"
#include "storage/internal/pg_pool.hpp"
#include "storage/internal/pg_rows.hpp"
#include "storage/postgres_tile_store.hpp"

// The columns of a TileVersionInfo, in the order read_version_row expects.
#define FLEETMAP_PG_VERSION_COLUMNS                                                                      \
  " v.ix, v.iy, v.version, v.parent_version, v.author, v.source, v.state, v.created_unix_ms, v.message," \
  " v.point_count, v.content_hash, v.blob_bytes, v.revision, v.rollback_of, v.evidence_json "

namespace fleetmap {
namespace pg {

constexpr int kVersionColumnCount = 15;

// The versions of `rows`, in their order.
Result<std::vector<TileVersionInfo>> collect_versions(const Rows& rows);
Status map_not_found(MapId map);
// NotFound unless the map exists.
Status require_map(PgConnection& db, MapId map);
// $1..$3: the map and the tile's key.
Params tile_params(MapId map, TileKey key);
// One version's row; NotFound names the map or the version that is missing.
Result<TileVersionInfo> load_version(PgConnection& db, MapId map, TileKey key, std::int64_t version);
// A listing's limit as a bound parameter.
std::int64_t capped_limit(std::size_t limit);

}  // namespace pg

struct PostgresTileStore::Impl {
  Impl(pg::ConnectOptions connect, int max_connections, std::chrono::milliseconds wait)
      : pool(std::move(connect), max_connections, wait) {}
  pg::ConnectionPool pool;

  // Runs `body(conn)` in one transaction, committing only if it succeeds.
  template <typename T, typename Body>
  Result<T> write(Body&& body) {
    FLEETMAP_ASSIGN_OR_RETURN(auto lease, pool.acquire());
    FLEETMAP_ASSIGN_OR_RETURN(pg::Transaction txn, pg::Transaction::begin(lease.conn()));
    Result<T> result = body(lease.conn());
    if (!result.ok()) return result;  // txn's destructor rolls back
    FLEETMAP_RETURN_IF_ERROR(txn.commit());
    return result;
  }
};

}  // namespace fleetmap
