// PostgresTileStore's reads (storage/tile_store.hpp): heads, versions, their
// bytes, histories and key-range listings, one statement each, so each sees
// one snapshot.
#include <algorithm>
#include <limits>

#include "storage/internal/key_range_query.hpp"
#include "storage/internal/pg_store_impl.hpp"
#include "storage/postgres_tile_store.hpp"
#include "storage/store_validation.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

using pg::capped_limit;
using pg::collect_versions;
using pg::kVersionColumnCount;
using pg::load_version;
using pg::Params;
using pg::PgConnection;
using pg::read_version_row;
using pg::require_map;
using pg::Rows;
using pg::tile_params;
using pg::Transaction;

// --- reads: one statement each, so each sees one snapshot ---

Result<TileVersionInfo> PostgresTileStore::head(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_ASSIGN_OR_RETURN(Rows r,
                            db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS "FROM tile_heads h JOIN tile_versions v "
                                     "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                                     "WHERE h.map_id = $1 AND h.ix = $2 AND h.iy = $3",
                                     tile_params(map, key)));
  if (r.empty()) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no published version");
  }
  return read_version_row(r, 0);
}

Result<TileVersionInfo> PostgresTileStore::version_info(MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  return load_version(lease.conn(), map, key, version);
}

Result<TileBlob> PostgresTileStore::read_head(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_ASSIGN_OR_RETURN(
      Rows r, db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS ", b.bytes FROM tile_heads h JOIN tile_versions v "
                       "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                       "JOIN tile_blobs b ON b.id = v.blob_id WHERE h.map_id = $1 AND h.ix = $2 AND h.iy = $3",
                       tile_params(map, key)));
  if (r.empty()) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no published version");
  }
  TileBlob blob;
  FLEETMAP_ASSIGN_OR_RETURN(blob.info, read_version_row(r, 0));
  blob.bytes = r.text(0, kVersionColumnCount);
  FLEETMAP_RETURN_IF_ERROR(verify_stored_blob(blob.info, blob.bytes));
  return blob;
}

Result<TileBlob> PostgresTileStore::read_version(MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS ", b.bytes FROM tile_versions v "
                                             "JOIN tile_blobs b ON b.id = v.blob_id "
                                             "WHERE v.map_id = $1 AND v.ix = $2 AND v.iy = $3 AND v.version = $4",
                                             tile_params(map, key).add(version)));
  if (r.empty()) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no version " + std::to_string(version));
  }
  TileBlob blob;
  FLEETMAP_ASSIGN_OR_RETURN(blob.info, read_version_row(r, 0));
  blob.bytes = r.text(0, kVersionColumnCount);
  FLEETMAP_RETURN_IF_ERROR(verify_stored_blob(blob.info, blob.bytes));
  return blob;
}

Result<std::vector<TileVersionInfo>> PostgresTileStore::history(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS "FROM tile_versions v "
                                             "WHERE v.map_id = $1 AND v.ix = $2 AND v.iy = $3 ORDER BY v.version",
                                             tile_params(map, key)));
  return collect_versions(r);
}

Result<std::vector<TileVersionInfo>> PostgresTileStore::list_heads(MapId map, std::optional<TileKeyRange> range) {
  TileKeyRange k{{-TileKey::kMaxTileIndex, -TileKey::kMaxTileIndex}, {TileKey::kMaxTileIndex, TileKey::kMaxTileIndex}};
  if (range) {
    FLEETMAP_RETURN_IF_ERROR(validate_key(range->min));
    FLEETMAP_RETURN_IF_ERROR(validate_key(range->max));
    if (range->min.ix > range->max.ix || range->min.iy > range->max.iy) {
      return InvalidArgument("key range min must not exceed max in ix or iy");
    }
    k = *range;
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  // As in the SQLite store: a narrow range seeks each column's iy range on
  // tile_heads' primary key, rather than filtering every tile of its columns.
  // OFFSET 0 keeps the planner from flattening the per-column subquery into
  // a join it may then order the other way round (small or unanalyzed maps).
  const bool per_column = static_cast<std::int64_t>(k.max.ix) - k.min.ix < key_range::kMaxSeekedKeyColumns;
  FLEETMAP_ASSIGN_OR_RETURN(
      Rows r, db.query(per_column ? "SELECT" FLEETMAP_PG_VERSION_COLUMNS
                                    "FROM generate_series($2::integer, $3::integer) AS cols(ix) CROSS JOIN LATERAL "
                                    "(SELECT h.ix, h.iy, h.version FROM tile_heads h WHERE h.map_id = $1 "
                                    "AND h.ix = cols.ix AND h.iy BETWEEN $4 AND $5 OFFSET 0) h "
                                    "JOIN tile_versions v "
                                    "ON v.map_id = $1 AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                                    "ORDER BY h.ix, h.iy"
                                  : "SELECT" FLEETMAP_PG_VERSION_COLUMNS "FROM tile_heads h JOIN tile_versions v "
                                    "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                                    "WHERE h.map_id = $1 AND h.ix BETWEEN $2 AND $3 AND h.iy BETWEEN $4 AND $5 "
                                    "ORDER BY h.ix, h.iy",
                       Params().add(map).add(k.min.ix).add(k.max.ix).add(k.min.iy).add(k.max.iy)));
  return collect_versions(r);
}

Result<std::vector<TileVersionInfo>> PostgresTileStore::changes_since(MapId map, std::int64_t since_revision,
                                                                      std::size_t limit) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS "FROM tile_versions v "
                                             "WHERE v.map_id = $1 AND v.revision > $2 ORDER BY v.revision LIMIT $3",
                                             Params().add(map).add(since_revision).add(capped_limit(limit))));
  return collect_versions(r);
}

Result<std::vector<TileVersionInfo>> PostgresTileStore::list_proposed(MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS "FROM tile_versions v WHERE "
                                             "v.map_id = $1 AND v.state = 'proposed' ORDER BY v.ix, v.iy, v.version",
                                             Params().add(map)));
  return collect_versions(r);
}
}  // namespace fleetmap
