#include "storage/postgres_tile_store.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include "storage/internal/key_range_query.hpp"
#include "storage/internal/pg_connection.hpp"
#include "storage/internal/pg_pool.hpp"
#include "storage/internal/pg_rows.hpp"
#include "storage/internal/pg_schema.hpp"
#include "storage/internal/pg_store_impl.hpp"
#include "storage/internal/version_ledger.hpp"
#include "storage/store_validation.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

using pg::ConnectionPool;
using pg::Params;
using pg::PgConnection;
using pg::Rows;
using pg::Savepoint;
using pg::Transaction;

namespace pg {

Result<TileVersionInfo> read_version_row(const Rows& r, int row) {
  TileVersionInfo info;
  info.key = {static_cast<std::int32_t>(r.int64(row, 0)), static_cast<std::int32_t>(r.int64(row, 1))};
  info.version = r.int64(row, 2);
  info.parent_version = r.optional_int64(row, 3);
  info.author = r.text(row, 4);
  const auto source = parse_version_source(r.text(row, 5));
  const auto state = parse_version_state(r.text(row, 6));
  if (!source || !state) return DataLoss("stored tile version has an unknown source or state");
  info.source = *source;
  info.state = *state;
  info.created_unix_ms = r.int64(row, 7);
  info.message = r.text(row, 8);
  info.point_count = static_cast<std::uint64_t>(r.int64(row, 9));
  info.content_hash = r.text(row, 10);
  info.blob_bytes = static_cast<std::uint64_t>(r.int64(row, 11));
  info.revision = r.optional_int64(row, 12);
  info.rollback_of = r.optional_int64(row, 13);
  info.evidence_json = r.text(row, 14);
  return info;
}

Status list_for_fusion(PgConnection& db, MapId map, TileKey key) {
  return db
      .query(
          "INSERT INTO tile_fusion_backlog (map_id, ix, iy, generation) VALUES ($1, $2, $3, 1) "
          "ON CONFLICT (map_id, ix, iy) DO UPDATE SET generation = tile_fusion_backlog.generation + 1",
          std::move(Params().add(map).add(key.ix).add(key.iy)))
      .status();
}

Result<std::vector<TileVersionInfo>> collect_versions(const Rows& rows) {
  std::vector<TileVersionInfo> out;
  out.reserve(static_cast<std::size_t>(rows.size()));
  for (int i = 0; i < rows.size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo info, read_version_row(rows, i));
    out.push_back(std::move(info));
  }
  return out;
}

Status map_not_found(MapId map) { return NotFound("map id " + std::to_string(map) + " does not exist"); }

Status require_map(PgConnection& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT 1 FROM maps WHERE id = $1", Params().add(map)));
  if (r.empty()) return map_not_found(map);
  return Status::Ok();
}

Params tile_params(MapId map, TileKey key) { return std::move(Params().add(map).add(key.ix).add(key.iy)); }

Result<TileVersionInfo> load_version(PgConnection& db, MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VERSION_COLUMNS "FROM tile_versions v "
                                             "WHERE v.map_id = $1 AND v.ix = $2 AND v.iy = $3 AND v.version = $4",
                                             tile_params(map, key).add(version)));
  if (r.empty()) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no version " + std::to_string(version));
  }
  return read_version_row(r, 0);
}

std::int64_t capped_limit(std::size_t limit) {
  return static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max()));
}

}  // namespace pg

namespace {

using pg::capped_limit;
using pg::collect_versions;
using pg::load_version;
using pg::map_not_found;
using pg::read_version_row;
using pg::require_map;
using pg::tile_params;

#define FLEETMAP_PG_MAP_COLUMNS                                                                                   \
  " id, name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, tile_size_m, quantization_m, created_unix_ms," \
  " description "

MapInfo read_map_row(const Rows& r, int row) {
  MapInfo m;
  m.id = r.int64(row, 0);
  m.name = r.text(row, 1);
  m.frame = r.text(row, 2);
  m.origin = {r.float64(row, 3), r.float64(row, 4), r.float64(row, 5)};
  m.tile_size_m = r.float64(row, 6);
  m.quantization_m = r.float64(row, 7);
  m.created_unix_ms = r.int64(row, 8);
  m.description = r.text(row, 9);
  return m;
}

// Takes the map's write lock (see the header) and returns the map. Every
// tile-writing transaction calls this first.
Result<MapInfo> lock_map(PgConnection& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(
      Rows lock, db.query("SELECT revision FROM map_revisions WHERE map_id = $1 FOR UPDATE", Params().add(map)));
  if (lock.empty()) return map_not_found(map);
  FLEETMAP_ASSIGN_OR_RETURN(Rows r,
                            db.query("SELECT" FLEETMAP_PG_MAP_COLUMNS "FROM maps WHERE id = $1", Params().add(map)));
  if (r.empty()) return map_not_found(map);
  return read_map_row(r, 0);
}

Result<std::optional<std::int64_t>> head_version(PgConnection& db, MapId map, TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT version FROM tile_heads WHERE map_id = $1 AND ix = $2 AND iy = $3",
                                             tile_params(map, key)));
  if (r.empty()) return std::optional<std::int64_t>();
  return std::optional<std::int64_t>(r.int64(0, 0));
}

Result<std::int64_t> next_version_number(PgConnection& db, MapId map, TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT COALESCE(MAX(version), 0) + 1 FROM tile_versions "
                                             "WHERE map_id = $1 AND ix = $2 AND iy = $3",
                                             tile_params(map, key)));
  return r.int64(0, 0);
}

Result<std::int64_t> take_revision(PgConnection& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("UPDATE map_revisions SET revision = revision + 1 WHERE map_id = $1 "
                                             "RETURNING revision",
                                             Params().add(map)));
  if (r.empty()) return map_not_found(map);
  return r.int64(0, 0);
}

Status set_head(PgConnection& db, MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_RETURN_IF_ERROR(db.query("INSERT INTO tile_heads (map_id, ix, iy, version) VALUES ($1, $2, $3, $4) "
                                    "ON CONFLICT (map_id, ix, iy) DO UPDATE SET version = excluded.version",
                                    tile_params(map, key).add(version))
                               .status());
  // A new head resets a scored tile's validity (its reports were about the
  // old version); tiles never scored keep having no validity row.
  return db
      .query(
          "INSERT INTO tile_fusion_backlog (map_id, ix, iy, generation) SELECT $1, $2, $3, 1 WHERE EXISTS "
          "(SELECT 1 FROM tile_validity WHERE map_id = $1 AND ix = $2 AND iy = $3) "
          "ON CONFLICT (map_id, ix, iy) DO UPDATE SET generation = tile_fusion_backlog.generation + 1",
          tile_params(map, key))
      .status();
}

// Stores the bytes once per content hash; returns the row id.
Result<std::int64_t> put_blob(PgConnection& db, const std::string& content_hash, const std::string& bytes) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows ins, db.query("INSERT INTO tile_blobs (content_hash, bytes) VALUES ($1, $2) "
                                               "ON CONFLICT (content_hash) DO NOTHING RETURNING id",
                                               Params().add(content_hash).add_bytea(bytes)));
  if (!ins.empty()) return ins.int64(0, 0);
  FLEETMAP_ASSIGN_OR_RETURN(Rows sel,
                            db.query("SELECT id FROM tile_blobs WHERE content_hash = $1", Params().add(content_hash)));
  if (sel.empty()) return Internal("blob row vanished after insert");
  return sel.int64(0, 0);
}

Status insert_version(PgConnection& db, MapId map, const TileVersionInfo& v, std::int64_t blob_id) {
  Params p = tile_params(map, v.key);
  p.add(v.version).add(v.parent_version).add(v.author).add(to_string(v.source)).add(to_string(v.state));
  p.add(v.created_unix_ms).add(v.message).add(static_cast<std::int64_t>(v.point_count)).add(v.content_hash);
  p.add(static_cast<std::int64_t>(v.blob_bytes)).add(v.revision).add(v.rollback_of).add(v.evidence_json).add(blob_id);
  return db
      .query(
          "INSERT INTO tile_versions (map_id, ix, iy, version, parent_version, author, source, state, "
          "created_unix_ms, message, point_count, content_hash, blob_bytes, revision, rollback_of, "
          "evidence_json, blob_id) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, "
          "$15, $16, $17)",
          p)
      .status();
}

// The SQL of the version ledger (storage/internal/version_ledger.hpp) on one
// connection, inside the transaction the caller opened. Writers serialize on
// the map's row lock (lock_map), taken first in every writing transaction.
class PgLedger {
 public:
  explicit PgLedger(PgConnection& db) : db_(db) {}

  Result<MapInfo> lock_map(MapId map) { return fleetmap::lock_map(db_, map); }
  Result<std::optional<std::int64_t>> head_version(MapId map, TileKey key) {
    return fleetmap::head_version(db_, map, key);
  }
  Result<TileVersionInfo> load_version(MapId map, TileKey key, std::int64_t version) {
    return fleetmap::load_version(db_, map, key, version);
  }
  Result<std::int64_t> next_version_number(MapId map, TileKey key) {
    return fleetmap::next_version_number(db_, map, key);
  }
  Result<std::int64_t> take_revision(MapId map) { return fleetmap::take_revision(db_, map); }
  Status set_head(MapId map, TileKey key, std::int64_t version) { return fleetmap::set_head(db_, map, key, version); }
  Result<std::int64_t> put_blob(const std::string& content_hash, const std::string& bytes) {
    return fleetmap::put_blob(db_, content_hash, bytes);
  }
  Status insert_version(MapId map, const TileVersionInfo& v, std::int64_t blob_id) {
    return fleetmap::insert_version(db_, map, v, blob_id);
  }

  Result<std::int64_t> blob_id(MapId map, TileKey key, std::int64_t version) {
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db_.query("SELECT blob_id FROM tile_versions "
                                                "WHERE map_id = $1 AND ix = $2 AND iy = $3 AND version = $4",
                                                tile_params(map, key).add(version)));
    if (r.empty()) return Internal("version " + std::to_string(version) + " of tile " + key_text(key) + " vanished");
    return r.int64(0, 0);
  }

  Status mark_published(MapId map, TileKey key, std::int64_t version, std::int64_t revision,
                        const std::string& reviewer, std::int64_t now_ms) {
    return db_
        .query(
            "UPDATE tile_versions SET state = 'published', revision = $5, reviewed_by = $6, "
            "reviewed_unix_ms = $7 WHERE map_id = $1 AND ix = $2 AND iy = $3 AND version = $4",
            tile_params(map, key).add(version).add(revision).add(reviewer).add(now_ms))
        .status();
  }

  Status mark_rejected(MapId map, TileKey key, std::int64_t version, const std::string& reviewer,
                       const std::string& reason, std::int64_t now_ms) {
    return db_
        .query(
            "UPDATE tile_versions SET state = 'rejected', reviewed_by = $5, review_note = $6, "
            "reviewed_unix_ms = $7 WHERE map_id = $1 AND ix = $2 AND iy = $3 AND version = $4",
            tile_params(map, key).add(version).add(reviewer).add(reason).add(now_ms))
        .status();
  }

 private:
  PgConnection& db_;
};

// The body of a commit inside an open transaction (or savepoint) that the
// caller rolls back on any error.
Result<TileVersionInfo> commit_in_transaction(PgConnection& db, MapId map, const CommitRequest& request,
                                              const CheckedCommit& checked) {
  PgLedger ledger(db);
  return ledger::commit_version(ledger, map, request, checked);
}

// The map's rows (maps, map_revisions) on a connection inside a transaction.
Result<MapInfo> insert_map(PgConnection& db, const MapInfo& info) {
  MapInfo stored = info;
  stored.created_unix_ms = now_unix_ms();
  Params p;
  p.add(stored.name).add(stored.frame).add(stored.origin.lat_deg).add(stored.origin.lon_deg).add(stored.origin.alt_m);
  p.add(stored.tile_size_m).add(stored.quantization_m).add(stored.created_unix_ms).add(stored.description);
  // ON CONFLICT: a concurrent create of the same name on another server
  // returns no row instead of aborting the transaction.
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("INSERT INTO maps (name, frame, origin_lat_deg, origin_lon_deg, "
                                             "origin_alt_m, tile_size_m, quantization_m, created_unix_ms, "
                                             "description) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) "
                                             "ON CONFLICT (name) DO NOTHING RETURNING id",
                                             p));
  if (r.empty()) return AlreadyExists("map '" + info.name + "' already exists");
  stored.id = r.int64(0, 0);
  FLEETMAP_RETURN_IF_ERROR(
      db.query("INSERT INTO map_revisions (map_id, revision) VALUES ($1, 0)", Params().add(stored.id)).status());
  return stored;
}

}  // namespace

// --- the batch ---

namespace {

// One transaction on one borrowed connection, holding the map's lock.
class PostgresWriteBatch final : public TileWriteBatch {
 public:
  PostgresWriteBatch(ConnectionPool::Lease lease, MapId map) : lease_(std::move(lease)), map_(map) {}
  Status start() {
    auto txn = Transaction::begin(lease_.conn());
    if (!txn.ok()) return txn.status();
    txn_.emplace(std::move(txn).value());
    // Lock now: the batch owns the map's writes from here to finish().
    return lock_map(lease_.conn(), map_).status();
  }
  // Starts the batch by creating its map; map_ is the new map's id.
  Result<MapInfo> start_with_new_map(const MapInfo& info) {
    auto txn = Transaction::begin(lease_.conn());
    if (!txn.ok()) return txn.status();
    txn_.emplace(std::move(txn).value());
    FLEETMAP_ASSIGN_OR_RETURN(MapInfo stored, insert_map(lease_.conn(), info));
    map_ = stored.id;
    FLEETMAP_RETURN_IF_ERROR(lock_map(lease_.conn(), map_).status());
    return stored;
  }

  Result<TileVersionInfo> commit(const CommitRequest& request) override {
    if (!txn_) return FailedPrecondition("write batch already finished");
    FLEETMAP_RETURN_IF_ERROR(poisoned_);
    FLEETMAP_ASSIGN_OR_RETURN(const CheckedCommit checked, check_commit_request(request));
    // A savepoint per commit: a refused commit undoes only its own writes.
    Result<TileVersionInfo> result = [&]() -> Result<TileVersionInfo> {
      FLEETMAP_ASSIGN_OR_RETURN(Savepoint savepoint, Savepoint::begin(lease_.conn()));
      FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo info, commit_in_transaction(lease_.conn(), map_, request, checked));
      FLEETMAP_RETURN_IF_ERROR(savepoint.release());
      return info;
    }();
    // A lost connection takes the whole transaction with it: refuse the rest.
    if (!result.ok() && (!lease_.conn().healthy() || !lease_.conn().in_transaction())) {
      poisoned_ = Aborted("write batch was rolled back by the database after: " + result.status().message());
      txn_.reset();
    }
    return result;
  }

  Status finish() override {
    FLEETMAP_RETURN_IF_ERROR(poisoned_);
    if (!txn_) return FailedPrecondition("write batch already finished");
    Status status = txn_->commit();
    txn_.reset();
    return status;
  }

 private:
  // Declared first, destroyed last: the transaction ends before the
  // connection goes back to the pool.
  ConnectionPool::Lease lease_;
  std::optional<Transaction> txn_;
  MapId map_;
  Status poisoned_;
};

}  // namespace

// --- open ---

PostgresTileStore::PostgresTileStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PostgresTileStore::~PostgresTileStore() = default;

Result<std::unique_ptr<PostgresTileStore>> PostgresTileStore::open(const PostgresStoreOptions& options) {
  if (options.uri.empty()) return InvalidArgument("postgresql store: empty connection URI");
  if (options.max_connections < 1 || options.max_connections > 256) {
    return InvalidArgument("postgresql store: max_connections must be within [1, 256]");
  }
  if (options.lock_timeout_ms < 1) return InvalidArgument("postgresql store: lock_timeout_ms must be >= 1");
  if (options.schema.size() > 63) return InvalidArgument("postgresql store: schema name longer than 63 bytes");
  pg::ConnectOptions connect;
  connect.uri = options.uri;
  connect.schema = options.schema;
  connect.lock_timeout_ms = options.lock_timeout_ms;
  // search_path may name a schema that does not exist yet (PostgreSQL
  // accepts that); the migration creates it under its advisory lock.
  const std::string context = "opening PostgreSQL tile store";
  {
    auto conn = PgConnection::connect(connect);
    if (!conn.ok()) return conn.status().with_context(context);
    Status migrated = pg::migrate_to_latest(**conn, options.schema);
    if (!migrated.ok()) return migrated.with_context(context);
  }
  auto impl =
      std::make_unique<Impl>(connect, options.max_connections, std::chrono::milliseconds(options.lock_timeout_ms));
  return std::unique_ptr<PostgresTileStore>(new PostgresTileStore(std::move(impl)));
}

Result<int> PostgresTileStore::schema_version() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  return pg::schema_version(lease.conn());
}

// --- maps ---

Result<MapInfo> PostgresTileStore::create_map(const MapInfo& info) {
  FLEETMAP_RETURN_IF_ERROR(validate_map_info(info));
  return impl_->write<MapInfo>([&](PgConnection& db) { return insert_map(db, info); });
}

Result<MapInfo> PostgresTileStore::map_info(const std::string& name) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  FLEETMAP_ASSIGN_OR_RETURN(
      Rows r, lease.conn().query("SELECT" FLEETMAP_PG_MAP_COLUMNS "FROM maps WHERE name = $1", Params().add(name)));
  if (r.empty()) return NotFound("map '" + name + "' does not exist");
  return read_map_row(r, 0);
}

Result<std::vector<MapInfo>> PostgresTileStore::list_maps() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  // COLLATE "C": byte order, the same as SQLite's, whatever the database locale.
  FLEETMAP_ASSIGN_OR_RETURN(
      Rows r, lease.conn().query("SELECT" FLEETMAP_PG_MAP_COLUMNS "FROM maps ORDER BY name COLLATE \"C\""));
  std::vector<MapInfo> maps;
  for (int i = 0; i < r.size(); ++i) maps.push_back(read_map_row(r, i));
  return maps;
}

Result<std::int64_t> PostgresTileStore::current_revision(MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  FLEETMAP_ASSIGN_OR_RETURN(
      Rows r, lease.conn().query("SELECT revision FROM map_revisions WHERE map_id = $1", Params().add(map)));
  if (r.empty()) return map_not_found(map);
  return r.int64(0, 0);
}

// --- commits ---

Result<TileVersionInfo> PostgresTileStore::commit(MapId map, const CommitRequest& request) {
  // Hashing and blob checks happen before any lock is taken.
  FLEETMAP_ASSIGN_OR_RETURN(const CheckedCommit checked, check_commit_request(request));
  return impl_->write<TileVersionInfo>(
      [&](PgConnection& db) { return commit_in_transaction(db, map, request, checked); });
}

Result<std::unique_ptr<TileWriteBatch>> PostgresTileStore::begin_batch(MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  auto batch = std::make_unique<PostgresWriteBatch>(std::move(lease), map);
  FLEETMAP_RETURN_IF_ERROR(batch->start());
  return std::unique_ptr<TileWriteBatch>(std::move(batch));
}

Result<NewMapBatch> PostgresTileStore::begin_batch_with_new_map(const MapInfo& info) {
  FLEETMAP_RETURN_IF_ERROR(validate_map_info(info));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  auto batch = std::make_unique<PostgresWriteBatch>(std::move(lease), MapId{0});
  FLEETMAP_ASSIGN_OR_RETURN(MapInfo stored, batch->start_with_new_map(info));
  NewMapBatch out;
  out.map = stored;
  out.batch = std::move(batch);
  return out;
}

Result<TileVersionInfo> PostgresTileStore::publish_version(MapId map, TileKey key, std::int64_t version,
                                                           const std::string& author) {
  FLEETMAP_RETURN_IF_ERROR(ledger::validate_review(key, author, "", "publication note"));
  return impl_->write<TileVersionInfo>([&](PgConnection& db) {
    PgLedger ledger(db);
    return ledger::publish_proposed(ledger, map, key, version, author);
  });
}

Result<TileVersionInfo> PostgresTileStore::reject_version(MapId map, TileKey key, std::int64_t version,
                                                          const std::string& author, const std::string& reason) {
  FLEETMAP_RETURN_IF_ERROR(ledger::validate_review(key, author, reason, "rejection reason"));
  return impl_->write<TileVersionInfo>([&](PgConnection& db) {
    PgLedger ledger(db);
    return ledger::reject_proposed(ledger, map, key, version, author, reason);
  });
}

Result<TileVersionInfo> PostgresTileStore::rollback(MapId map, TileKey key, std::int64_t to_version,
                                                    std::int64_t based_on_version, const std::string& author,
                                                    const std::string& message) {
  FLEETMAP_RETURN_IF_ERROR(ledger::validate_review(key, author, message, "rollback message"));
  return impl_->write<TileVersionInfo>([&](PgConnection& db) {
    PgLedger ledger(db);
    return ledger::restore_published(ledger, map, key, to_version, based_on_version, author, message);
  });
}

}  // namespace fleetmap
