// SqliteTileStore's reads (storage/tile_store.hpp): heads, versions, their
// bytes, histories and key-range listings, each on a pooled read connection.
#include <algorithm>
#include <limits>

#include "storage/internal/key_range_query.hpp"
#include "storage/internal/sqlite_store_impl.hpp"
#include "storage/sqlite_tile_store.hpp"
#include "storage/store_validation.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

using sqlite::collect_versions;
using sqlite::kVersionColumnCount;
using sqlite::load_version;
using sqlite::read_version_row;
using sqlite::require_map;
using sqlite::SqliteDb;
using sqlite::Statement;
using sqlite::Transaction;

// --- reads ---

Result<TileVersionInfo> SqliteTileStore::head(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_ASSIGN_OR_RETURN(
      Statement s, db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS "FROM tile_heads h JOIN tile_versions v "
                              "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                              "WHERE h.map_id = ?1 AND h.ix = ?2 AND h.iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no published version");
  }
  return read_version_row(s);
}

Result<TileVersionInfo> SqliteTileStore::version_info(MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  return load_version(lease.db(), map, key, version);
}

Result<TileBlob> SqliteTileStore::read_head(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  // One statement: the version row and its bytes come from one snapshot.
  FLEETMAP_ASSIGN_OR_RETURN(
      Statement s, db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS ", b.bytes FROM tile_heads h JOIN tile_versions v "
                              "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                              "JOIN tile_blobs b ON b.id = v.blob_id "
                              "WHERE h.map_id = ?1 AND h.ix = ?2 AND h.iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no published version");
  }
  TileBlob blob;
  FLEETMAP_ASSIGN_OR_RETURN(blob.info, read_version_row(s));
  blob.bytes = s.column_blob(kVersionColumnCount);
  FLEETMAP_RETURN_IF_ERROR(verify_stored_blob(blob.info, blob.bytes));
  return blob;
}

Result<TileBlob> SqliteTileStore::read_version(MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS ", b.bytes FROM tile_versions v "
                                       "JOIN tile_blobs b ON b.id = v.blob_id "
                                       "WHERE v.map_id = ?1 AND v.ix = ?2 AND v.iy = ?3 AND v.version = ?4"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, version);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no version " + std::to_string(version));
  }
  TileBlob blob;
  FLEETMAP_ASSIGN_OR_RETURN(blob.info, read_version_row(s));
  blob.bytes = s.column_blob(kVersionColumnCount);
  FLEETMAP_RETURN_IF_ERROR(verify_stored_blob(blob.info, blob.bytes));
  return blob;
}

Result<std::vector<TileVersionInfo>> SqliteTileStore::history(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS "FROM tile_versions v "
                                       "WHERE v.map_id = ?1 AND v.ix = ?2 AND v.iy = ?3 ORDER BY v.version"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  return collect_versions(s);
}

Result<std::vector<TileVersionInfo>> SqliteTileStore::list_heads(MapId map, std::optional<TileKeyRange> range) {
  TileKeyRange r{{-TileKey::kMaxTileIndex, -TileKey::kMaxTileIndex}, {TileKey::kMaxTileIndex, TileKey::kMaxTileIndex}};
  if (range) {
    FLEETMAP_RETURN_IF_ERROR(validate_key(range->min));
    FLEETMAP_RETURN_IF_ERROR(validate_key(range->max));
    if (range->min.ix > range->max.ix || range->min.iy > range->max.iy) {
      return InvalidArgument("key range min must not exceed max in ix or iy");
    }
    r = *range;
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  // On tile_heads' primary key (map_id, ix, iy) a range on ix leaves iy a
  // filter: every stored tile of those columns is visited, so a window would
  // cost the map's height. A narrow range seeks each column's iy range
  // instead (cost: the tiles returned plus one seek per column); a wide one
  // (the whole map) scans.
  const bool per_column = static_cast<std::int64_t>(r.max.ix) - r.min.ix < key_range::kMaxSeekedKeyColumns;
  FLEETMAP_ASSIGN_OR_RETURN(
      Statement s,
      db.prepare(per_column ? "WITH RECURSIVE cols(ix) AS (SELECT ?2 UNION ALL SELECT ix + 1 FROM cols WHERE ix < ?3) "
                              "SELECT" FLEETMAP_VERSION_COLUMNS
                              "FROM cols CROSS JOIN tile_heads h CROSS JOIN tile_versions v "
                              "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                              "WHERE h.map_id = ?1 AND h.ix = cols.ix AND h.iy BETWEEN ?4 AND ?5 "
                              "ORDER BY h.ix, h.iy"
                            : "SELECT" FLEETMAP_VERSION_COLUMNS "FROM tile_heads h JOIN tile_versions v "
                              "ON v.map_id = h.map_id AND v.ix = h.ix AND v.iy = h.iy AND v.version = h.version "
                              "WHERE h.map_id = ?1 AND h.ix BETWEEN ?2 AND ?3 AND h.iy BETWEEN ?4 AND ?5 "
                              "ORDER BY h.ix, h.iy"));
  s.bind(1, map).bind(2, std::int64_t{r.min.ix}).bind(3, std::int64_t{r.max.ix});
  s.bind(4, std::int64_t{r.min.iy}).bind(5, std::int64_t{r.max.iy});
  return collect_versions(s);
}

Result<std::vector<TileVersionInfo>> SqliteTileStore::changes_since(MapId map, std::int64_t since_revision,
                                                                    std::size_t limit) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS "FROM tile_versions v "
                                       "WHERE v.map_id = ?1 AND v.revision > ?2 ORDER BY v.revision LIMIT ?3"));
  const auto capped = static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max()));
  s.bind(1, map).bind(2, since_revision).bind(3, capped);
  return collect_versions(s);
}

Result<std::vector<TileVersionInfo>> SqliteTileStore::list_proposed(MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS "FROM tile_versions v "
                                       "WHERE v.map_id = ?1 AND v.state = 'proposed' ORDER BY v.ix, v.iy, v.version"));
  s.bind(1, map);
  return collect_versions(s);
}
}  // namespace fleetmap
