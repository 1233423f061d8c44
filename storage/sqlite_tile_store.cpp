#include "storage/sqlite_tile_store.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <utility>

#include "storage/internal/key_range_query.hpp"
#include "storage/internal/sqlite_db.hpp"
#include "storage/internal/sqlite_rows.hpp"
#include "storage/internal/sqlite_schema.hpp"
#include "storage/internal/sqlite_store_impl.hpp"
#include "storage/internal/version_ledger.hpp"
#include "storage/store_validation.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

using sqlite::Savepoint;
using sqlite::SqliteDb;
using sqlite::Statement;
using sqlite::Transaction;
using sqlite::WriteLease;

namespace sqlite {

Result<TileVersionInfo> read_version_row(const Statement& s) {
  TileVersionInfo info;
  info.key = {static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))};
  info.version = s.column_int64(2);
  info.parent_version = s.column_optional_int64(3);
  info.author = s.column_text(4);
  const auto source = parse_version_source(s.column_text(5));
  const auto state = parse_version_state(s.column_text(6));
  if (!source || !state) return DataLoss("stored tile version has an unknown source or state");
  info.source = *source;
  info.state = *state;
  info.created_unix_ms = s.column_int64(7);
  info.message = s.column_text(8);
  info.point_count = static_cast<std::uint64_t>(s.column_int64(9));
  info.content_hash = s.column_text(10);
  info.blob_bytes = static_cast<std::uint64_t>(s.column_int64(11));
  info.revision = s.column_optional_int64(12);
  info.rollback_of = s.column_optional_int64(13);
  info.evidence_json = s.column_text(14);
  return info;
}

Status list_for_fusion(SqliteDb& db, MapId map, TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("INSERT INTO tile_fusion_backlog (map_id, ix, iy, generation) "
                                                    "VALUES (?1, ?2, ?3, 1) ON CONFLICT (map_id, ix, iy) "
                                                    "DO UPDATE SET generation = generation + 1"));
  return s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).run();
}

Result<std::vector<TileVersionInfo>> collect_versions(Statement& s) {
  std::vector<TileVersionInfo> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo info, read_version_row(s));
    out.push_back(std::move(info));
  }
  return out;
}

Status require_map(SqliteDb& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT 1 FROM maps WHERE id = ?1"));
  s.bind(1, map);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("map id " + std::to_string(map) + " does not exist");
  return Status::Ok();
}

Result<TileVersionInfo> load_version(SqliteDb& db, MapId map, TileKey key, std::int64_t version) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT" FLEETMAP_VERSION_COLUMNS "FROM tile_versions v "
                                       "WHERE v.map_id = ?1 AND v.ix = ?2 AND v.iy = ?3 AND v.version = ?4"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, version);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has no version " + std::to_string(version));
  }
  return read_version_row(s);
}

}  // namespace sqlite

namespace {

using sqlite::collect_versions;
using sqlite::load_version;
using sqlite::read_version_row;
using sqlite::require_map;

MapInfo read_map_row(const Statement& s) {
  MapInfo m;
  m.id = s.column_int64(0);
  m.name = s.column_text(1);
  m.frame = s.column_text(2);
  m.origin = {s.column_double(3), s.column_double(4), s.column_double(5)};
  m.tile_size_m = s.column_double(6);
  m.quantization_m = s.column_double(7);
  m.created_unix_ms = s.column_int64(8);
  m.description = s.column_text(9);
  return m;
}
#define FLEETMAP_MAP_COLUMNS                                                                                      \
  " id, name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, tile_size_m, quantization_m, created_unix_ms," \
  " description "

Result<MapInfo> load_map(SqliteDb& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT" FLEETMAP_MAP_COLUMNS "FROM maps WHERE id = ?1"));
  s.bind(1, map);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("map id " + std::to_string(map) + " does not exist");
  return read_map_row(s);
}

Result<std::optional<std::int64_t>> head_version(SqliteDb& db, MapId map, TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT version FROM tile_heads WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return std::optional<std::int64_t>();
  return std::optional<std::int64_t>(s.column_int64(0));
}

Result<std::int64_t> next_version_number(SqliteDb& db, MapId map, TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT COALESCE(MAX(version), 0) + 1 FROM tile_versions "
                                                    "WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return Internal("no result for next version number");
  return s.column_int64(0);
}

// Takes the map's next revision (one per publication).
Result<std::int64_t> take_revision(SqliteDb& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(
      Statement s, db.prepare("UPDATE map_revisions SET revision = revision + 1 WHERE map_id = ?1 RETURNING revision"));
  s.bind(1, map);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("map id " + std::to_string(map) + " does not exist");
  const std::int64_t revision = s.column_int64(0);
  FLEETMAP_ASSIGN_OR_RETURN(const bool more, s.step());  // finish the statement before the next one
  (void)more;
  return revision;
}

Status set_head(SqliteDb& db, MapId map, TileKey key, std::int64_t version) {
  {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("INSERT INTO tile_heads (map_id, ix, iy, version) "
                                                      "VALUES (?1, ?2, ?3, ?4) ON CONFLICT (map_id, ix, iy) "
                                                      "DO UPDATE SET version = excluded.version"));
    FLEETMAP_RETURN_IF_ERROR(
        s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, version).run());
  }
  // A new head resets a scored tile's validity (its reports were about the
  // old version); tiles never scored keep having no validity row.
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("INSERT INTO tile_fusion_backlog (map_id, ix, iy, generation) "
                                                    "SELECT ?1, ?2, ?3, 1 WHERE EXISTS (SELECT 1 FROM tile_validity "
                                                    "WHERE map_id = ?1 AND ix = ?2 AND iy = ?3) "
                                                    "ON CONFLICT (map_id, ix, iy) "
                                                    "DO UPDATE SET generation = generation + 1"));
  return s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).run();
}

// Stores the bytes once per content hash; returns the row id.
Result<std::int64_t> put_blob(SqliteDb& db, const std::string& content_hash, const std::string& bytes) {
  {
    FLEETMAP_ASSIGN_OR_RETURN(Statement ins, db.prepare("INSERT INTO tile_blobs (content_hash, bytes) VALUES (?1, ?2) "
                                                        "ON CONFLICT (content_hash) DO NOTHING"));
    FLEETMAP_RETURN_IF_ERROR(ins.bind(1, content_hash).bind_blob(2, bytes).run());
  }
  FLEETMAP_ASSIGN_OR_RETURN(Statement sel, db.prepare("SELECT id FROM tile_blobs WHERE content_hash = ?1"));
  sel.bind(1, content_hash);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, sel.step());
  if (!row) return Internal("blob row vanished after insert");
  return sel.column_int64(0);
}

Status insert_version(SqliteDb& db, MapId map, const TileVersionInfo& v, std::int64_t blob_id) {
  FLEETMAP_ASSIGN_OR_RETURN(
      Statement s,
      db.prepare("INSERT INTO tile_versions (map_id, ix, iy, version, parent_version, author, source, state, "
                 "created_unix_ms, message, point_count, content_hash, blob_bytes, revision, rollback_of, "
                 "evidence_json, blob_id) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, "
                 "?15, ?16, ?17)"));
  s.bind(1, map)
      .bind(2, std::int64_t{v.key.ix})
      .bind(3, std::int64_t{v.key.iy})
      .bind(4, v.version)
      .bind(5, v.parent_version)
      .bind(6, v.author)
      .bind(7, to_string(v.source))
      .bind(8, to_string(v.state))
      .bind(9, v.created_unix_ms)
      .bind(10, v.message)
      .bind(11, static_cast<std::int64_t>(v.point_count))
      .bind(12, v.content_hash)
      .bind(13, static_cast<std::int64_t>(v.blob_bytes))
      .bind(14, v.revision)
      .bind(15, v.rollback_of)
      .bind(16, v.evidence_json)
      .bind(17, blob_id);
  return s.run();
}

// The SQL of the version ledger (storage/internal/version_ledger.hpp) on the
// write connection, inside the transaction the caller opened. SQLite has one
// writer at a time (IMMEDIATE transactions), so "locking" the map only reads it.
class SqliteLedger {
 public:
  explicit SqliteLedger(SqliteDb& db) : db_(db) {}

  Result<MapInfo> lock_map(MapId map) { return load_map(db_, map); }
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
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_.prepare("SELECT blob_id FROM tile_versions "
                                                       "WHERE map_id = ?1 AND ix = ?2 AND iy = ?3 AND version = ?4"));
    s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, version);
    FLEETMAP_ASSIGN_OR_RETURN(const bool found, s.step());
    if (!found) return Internal("version " + std::to_string(version) + " of tile " + key_text(key) + " vanished");
    return s.column_int64(0);
  }

  Status mark_published(MapId map, TileKey key, std::int64_t version, std::int64_t revision,
                        const std::string& reviewer, std::int64_t now_ms) {
    FLEETMAP_ASSIGN_OR_RETURN(
        Statement s, db_.prepare("UPDATE tile_versions SET state = 'published', revision = ?5, reviewed_by = ?6, "
                                 "reviewed_unix_ms = ?7 WHERE map_id = ?1 AND ix = ?2 AND iy = ?3 AND version = ?4"));
    s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, version);
    return s.bind(5, revision).bind(6, reviewer).bind(7, now_ms).run();
  }

  Status mark_rejected(MapId map, TileKey key, std::int64_t version, const std::string& reviewer,
                       const std::string& reason, std::int64_t now_ms) {
    FLEETMAP_ASSIGN_OR_RETURN(
        Statement s, db_.prepare("UPDATE tile_versions SET state = 'rejected', reviewed_by = ?5, review_note = ?6, "
                                 "reviewed_unix_ms = ?7 WHERE map_id = ?1 AND ix = ?2 AND iy = ?3 AND version = ?4"));
    s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, version);
    return s.bind(5, reviewer).bind(6, reason).bind(7, now_ms).run();
  }

 private:
  SqliteDb& db_;
};

// The body of a commit; runs inside an open transaction or savepoint on the
// write connection, which the caller rolls back on any error.
Result<TileVersionInfo> commit_in_transaction(SqliteDb& db, MapId map, const CommitRequest& request,
                                              const CheckedCommit& checked) {
  SqliteLedger ledger(db);
  return ledger::commit_version(ledger, map, request, checked);
}

}  // namespace

// --- the batch ---

namespace {

// One IMMEDIATE transaction holding the write connection; used by one thread.
class SqliteWriteBatch final : public TileWriteBatch {
 public:
  SqliteWriteBatch(WriteLease lock, Transaction txn, SqliteDb* db, MapId map)
      : lock_(std::move(lock)), txn_(std::move(txn)), db_(db), map_(map) {}

  Result<TileVersionInfo> commit(const CommitRequest& request) override {
    if (!txn_) return FailedPrecondition("write batch already finished");
    FLEETMAP_RETURN_IF_ERROR(poisoned_);
    FLEETMAP_ASSIGN_OR_RETURN(const CheckedCommit checked, check_commit_request(request));
    // A savepoint per commit: a refused commit (conflict, bad blob) undoes
    // only its own writes and the batch carries on.
    Result<TileVersionInfo> result = [&]() -> Result<TileVersionInfo> {
      FLEETMAP_ASSIGN_OR_RETURN(Savepoint savepoint, Savepoint::begin(*db_));
      FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo info, commit_in_transaction(*db_, map_, request, checked));
      FLEETMAP_RETURN_IF_ERROR(savepoint.release());
      return info;
    }();
    // After some errors (disk full, I/O) SQLite rolls the whole transaction
    // back by itself; later writes would then each commit on their own, so
    // the batch refuses everything from here on.
    if (!result.ok() && !db_->in_transaction()) {
      poisoned_ = Aborted("write batch was rolled back by the database after: " + result.status().message());
      txn_.reset();
      lock_.release();
    }
    return result;
  }

  Status finish() override {
    FLEETMAP_RETURN_IF_ERROR(poisoned_);
    if (!txn_) return FailedPrecondition("write batch already finished");
    Status status = txn_->commit();
    txn_.reset();  // rolls back if the commit failed
    lock_.release();
    return status;
  }

 private:
  // Declared first, destroyed last: the transaction ends before the lock goes.
  WriteLease lock_;
  std::optional<Transaction> txn_;
  SqliteDb* db_;
  MapId map_;
  Status poisoned_;  // set once the database dropped the transaction
};

}  // namespace

// --- open ---

SqliteTileStore::SqliteTileStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SqliteTileStore::~SqliteTileStore() = default;

Result<std::unique_ptr<SqliteTileStore>> SqliteTileStore::open(const SqliteStoreOptions& options) {
  if (options.path.empty()) return InvalidArgument("sqlite store: empty database path");
  if (options.path == ":memory:" || options.path.rfind("file:", 0) == 0) {
    return InvalidArgument("sqlite store needs a file path (its connections share the file)");
  }
  if (options.read_connections < 1 || options.read_connections > 64) {
    return InvalidArgument("sqlite store: read_connections must be within [1, 64]");
  }
  if (options.busy_timeout_ms < 0) return InvalidArgument("sqlite store: busy_timeout_ms must be >= 0");
  if (options.reader_cache_kib < 64 || options.reader_cache_kib > (1 << 20)) {
    return InvalidArgument("sqlite store: reader_cache_kib must be within [64, 1048576]");
  }

  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->lock_timeout = std::chrono::milliseconds(options.busy_timeout_ms);
  const std::string context = "opening tile store " + options.path;

  sqlite::OpenOptions writer_options;
  writer_options.busy_timeout_ms = options.busy_timeout_ms;
  auto writer = SqliteDb::open(options.path, writer_options);
  if (!writer.ok()) return writer.status().with_context(context);
  impl->writer = std::move(writer).value();
  SqliteDb& db = *impl->writer;

  // WAL: readers never block the writer nor see a half-done transaction.
  auto mode = db.query_text("PRAGMA journal_mode = WAL");
  if (!mode.ok()) return mode.status().with_context(context);
  if (*mode != "wal") return FailedPrecondition(context + ": cannot switch to WAL journal (got " + *mode + ")");
  // FULL: the WAL is fsynced at every commit, so an acknowledged commit
  // survives power loss, not only a process crash (NORMAL would not).
  Status status = db.exec("PRAGMA synchronous = FULL");
  // After a big import the WAL can reach the import's size; truncate it back
  // to 64 MiB at the next checkpoint instead of keeping the file that large.
  if (status.ok()) status = db.exec("PRAGMA journal_size_limit = 67108864");
  if (status.ok()) status = sqlite::migrate_to_latest(db);
  if (!status.ok()) return status.with_context(context);

  sqlite::OpenOptions reader_options;
  reader_options.create = false;
  reader_options.query_only = true;
  reader_options.busy_timeout_ms = options.busy_timeout_ms;
  for (int i = 0; i < options.read_connections; ++i) {
    auto reader = SqliteDb::open(options.path, reader_options);
    if (!reader.ok()) return reader.status().with_context(context);
    // A larger page cache per reader keeps the hot part of tile_heads and
    // tile_versions in memory (SQLite's default is 2 MiB).
    const std::string cache = "PRAGMA cache_size = -" + std::to_string(options.reader_cache_kib);
    Status cached = (*reader)->exec(cache.c_str());
    if (!cached.ok()) return cached.with_context(context);
    impl->idle_readers.push_back(std::move(reader).value());
  }
  return std::unique_ptr<SqliteTileStore>(new SqliteTileStore(std::move(impl)));
}

Result<int> SqliteTileStore::schema_version() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  return sqlite::schema_version(lease.db());
}

// --- maps ---

namespace {

// The map's rows (maps, map_revisions) on a connection inside a transaction.
Result<MapInfo> insert_map(SqliteDb& db, const MapInfo& info) {
  {
    FLEETMAP_ASSIGN_OR_RETURN(Statement taken, db.prepare("SELECT 1 FROM maps WHERE name = ?1"));
    taken.bind(1, info.name);
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, taken.step());
    if (row) return AlreadyExists("map '" + info.name + "' already exists");
  }
  MapInfo stored = info;
  stored.created_unix_ms = now_unix_ms();
  {
    FLEETMAP_ASSIGN_OR_RETURN(Statement ins,
                              db.prepare("INSERT INTO maps (name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, "
                                         "tile_size_m, quantization_m, created_unix_ms, description) "
                                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)"));
    ins.bind(1, stored.name)
        .bind(2, stored.frame)
        .bind(3, stored.origin.lat_deg)
        .bind(4, stored.origin.lon_deg)
        .bind(5, stored.origin.alt_m)
        .bind(6, stored.tile_size_m)
        .bind(7, stored.quantization_m)
        .bind(8, stored.created_unix_ms)
        .bind(9, stored.description);
    FLEETMAP_RETURN_IF_ERROR(ins.run());
  }
  stored.id = db.last_insert_rowid();
  FLEETMAP_ASSIGN_OR_RETURN(Statement rev, db.prepare("INSERT INTO map_revisions (map_id, revision) VALUES (?1, 0)"));
  FLEETMAP_RETURN_IF_ERROR(rev.bind(1, stored.id).run());
  return stored;
}

}  // namespace

Result<MapInfo> SqliteTileStore::create_map(const MapInfo& info) {
  FLEETMAP_RETURN_IF_ERROR(validate_map_info(info));
  return impl_->write<MapInfo>([&](SqliteDb& db) { return insert_map(db, info); });
}

Result<MapInfo> SqliteTileStore::map_info(const std::string& name) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT" FLEETMAP_MAP_COLUMNS "FROM maps WHERE name = ?1"));
  s.bind(1, name);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("map '" + name + "' does not exist");
  return read_map_row(s);
}

Result<std::vector<MapInfo>> SqliteTileStore::list_maps() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT" FLEETMAP_MAP_COLUMNS "FROM maps ORDER BY name"));
  std::vector<MapInfo> maps;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    maps.push_back(read_map_row(s));
  }
  return maps;
}

Result<std::int64_t> SqliteTileStore::current_revision(MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT revision FROM map_revisions WHERE map_id = ?1"));
  s.bind(1, map);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("map id " + std::to_string(map) + " does not exist");
  return s.column_int64(0);
}

// --- commits ---

Result<TileVersionInfo> SqliteTileStore::commit(MapId map, const CommitRequest& request) {
  // Hashing and blob checks happen before the write lock: writers hold it
  // only for the database work.
  FLEETMAP_ASSIGN_OR_RETURN(const CheckedCommit checked, check_commit_request(request));
  return impl_->write<TileVersionInfo>([&](SqliteDb& db) { return commit_in_transaction(db, map, request, checked); });
}

Result<std::unique_ptr<TileWriteBatch>> SqliteTileStore::begin_batch(MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lock, impl_->lock_writer());
  SqliteDb& db = *impl_->writer;
  FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(db));
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  return std::unique_ptr<TileWriteBatch>(new SqliteWriteBatch(std::move(lock), std::move(txn), &db, map));
}

Result<NewMapBatch> SqliteTileStore::begin_batch_with_new_map(const MapInfo& info) {
  FLEETMAP_RETURN_IF_ERROR(validate_map_info(info));
  FLEETMAP_ASSIGN_OR_RETURN(auto lock, impl_->lock_writer());
  SqliteDb& db = *impl_->writer;
  FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(db));
  FLEETMAP_ASSIGN_OR_RETURN(MapInfo stored, insert_map(db, info));  // txn's destructor rolls back on error
  NewMapBatch out;
  out.map = stored;
  out.batch.reset(new SqliteWriteBatch(std::move(lock), std::move(txn), &db, stored.id));
  return out;
}

Result<TileVersionInfo> SqliteTileStore::publish_version(MapId map, TileKey key, std::int64_t version,
                                                         const std::string& author) {
  FLEETMAP_RETURN_IF_ERROR(ledger::validate_review(key, author, "", "publication note"));
  return impl_->write<TileVersionInfo>([&](SqliteDb& db) {
    SqliteLedger ledger(db);
    return ledger::publish_proposed(ledger, map, key, version, author);
  });
}

Result<TileVersionInfo> SqliteTileStore::reject_version(MapId map, TileKey key, std::int64_t version,
                                                        const std::string& author, const std::string& reason) {
  FLEETMAP_RETURN_IF_ERROR(ledger::validate_review(key, author, reason, "rejection reason"));
  return impl_->write<TileVersionInfo>([&](SqliteDb& db) {
    SqliteLedger ledger(db);
    return ledger::reject_proposed(ledger, map, key, version, author, reason);
  });
}

Result<TileVersionInfo> SqliteTileStore::rollback(MapId map, TileKey key, std::int64_t to_version,
                                                  std::int64_t based_on_version, const std::string& author,
                                                  const std::string& message) {
  FLEETMAP_RETURN_IF_ERROR(ledger::validate_review(key, author, message, "rollback message"));
  return impl_->write<TileVersionInfo>([&](SqliteDb& db) {
    SqliteLedger ledger(db);
    return ledger::restore_published(ledger, map, key, to_version, based_on_version, author, message);
  });
}

}  // namespace fleetmap
