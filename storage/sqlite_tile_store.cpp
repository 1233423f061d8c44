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
#include "storage/internal/version_ledger.hpp"
#include "storage/store_validation.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

using sqlite::Savepoint;
using sqlite::SqliteDb;
using sqlite::Statement;
using sqlite::Transaction;

namespace {

// The columns of a TileVersionInfo, in the order read_version_row expects.
#define FLEETMAP_VERSION_COLUMNS                                                                         \
  " v.ix, v.iy, v.version, v.parent_version, v.author, v.source, v.state, v.created_unix_ms, v.message," \
  " v.point_count, v.content_hash, v.blob_bytes, v.revision, v.rollback_of, v.evidence_json "
constexpr int kVersionColumnCount = 15;

}  // namespace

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

}  // namespace sqlite

namespace {

using sqlite::read_version_row;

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

Status require_map(SqliteDb& db, MapId map) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT 1 FROM maps WHERE id = ?1"));
  s.bind(1, map);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("map id " + std::to_string(map) + " does not exist");
  return Status::Ok();
}

Result<std::optional<std::int64_t>> head_version(SqliteDb& db, MapId map, TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            db.prepare("SELECT version FROM tile_heads WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return std::optional<std::int64_t>();
  return std::optional<std::int64_t>(s.column_int64(0));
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

// --- Impl: the connections ---

namespace {

// Exclusive use of the write connection, waited for with a timeout. A mutex
// plus condition variable rather than std::timed_mutex: the latter's
// try_lock_for is pthread_mutex_clocklock, which ThreadSanitizer (GCC 12)
// does not intercept, so it would hide real races behind false reports.
class WriteGate {
 public:
  bool acquire_for(std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!released_.wait_for(lock, timeout, [this] { return !held_; })) return false;
    held_ = true;
    return true;
  }
  void release() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      held_ = false;
    }
    released_.notify_one();
  }

 private:
  std::mutex mutex_;
  std::condition_variable released_;
  bool held_ = false;
};

// RAII ownership of the gate; movable, released at most once.
class WriteLease {
 public:
  explicit WriteLease(WriteGate* gate) : gate_(gate) {}
  WriteLease(WriteLease&& other) noexcept : gate_(std::exchange(other.gate_, nullptr)) {}
  WriteLease& operator=(WriteLease&&) = delete;
  ~WriteLease() { release(); }
  void release() {
    if (gate_ != nullptr) std::exchange(gate_, nullptr)->release();
  }

 private:
  WriteGate* gate_;
};

}  // namespace

struct SqliteTileStore::Impl {
  SqliteStoreOptions options;
  std::chrono::milliseconds lock_timeout{5000};

  WriteGate write_gate;  // guards `writer`
  std::unique_ptr<SqliteDb> writer;

  std::mutex pool_mutex;
  std::condition_variable pool_cv;
  std::vector<std::unique_ptr<SqliteDb>> idle_readers;

  // A read connection borrowed from the pool for the duration of one call.
  class ReaderLease {
   public:
    ReaderLease(Impl* impl, std::unique_ptr<SqliteDb> db) : impl_(impl), db_(std::move(db)) {}
    ReaderLease(ReaderLease&&) = default;
    ReaderLease& operator=(ReaderLease&&) = delete;
    ~ReaderLease() {
      if (db_ == nullptr) return;
      {
        std::lock_guard<std::mutex> lock(impl_->pool_mutex);
        impl_->idle_readers.push_back(std::move(db_));
      }
      impl_->pool_cv.notify_one();
    }
    SqliteDb& db() { return *db_; }

   private:
    Impl* impl_;
    std::unique_ptr<SqliteDb> db_;
  };

  Result<ReaderLease> reader() {
    std::unique_lock<std::mutex> lock(pool_mutex);
    if (!pool_cv.wait_for(lock, lock_timeout, [this] { return !idle_readers.empty(); })) {
      return Unavailable("all " + std::to_string(options.read_connections) + " read connections are busy");
    }
    std::unique_ptr<SqliteDb> db = std::move(idle_readers.back());
    idle_readers.pop_back();
    return ReaderLease(this, std::move(db));
  }

  Result<WriteLease> lock_writer() {
    if (!write_gate.acquire_for(lock_timeout)) {
      return Unavailable("the store's write connection stayed busy for " + std::to_string(lock_timeout.count()) +
                         " ms (a long write batch?); retry");
    }
    return WriteLease(&write_gate);
  }

  // Runs `body(db)` inside one IMMEDIATE transaction on the write connection,
  // committing only if it succeeds.
  template <typename T, typename Body>
  Result<T> write(Body&& body) {
    FLEETMAP_ASSIGN_OR_RETURN(auto lock, lock_writer());
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*writer));
    Result<T> result = body(*writer);
    if (!result.ok()) return result;  // txn's destructor rolls back
    FLEETMAP_RETURN_IF_ERROR(txn.commit());
    return result;
  }
};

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

// --- validity ---

namespace {

TileValidity read_validity_row(const Statement& s) {
  TileValidity v;
  v.key = {static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))};
  v.score = s.column_double(2);
  v.flagged = s.column_int64(3) != 0;
  v.evidence_json = s.column_text(4);
  v.updated_unix_ms = s.column_int64(5);
  return v;
}

}  // namespace

Status SqliteTileStore::put_validity(MapId map, const TileValidity& validity) {
  FLEETMAP_RETURN_IF_ERROR(validate_validity(validity));
  auto done = impl_->write<bool>([&](SqliteDb& db) -> Result<bool> {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    FLEETMAP_ASSIGN_OR_RETURN(
        Statement s, db.prepare("INSERT INTO tile_validity (map_id, ix, iy, score, flagged, evidence_json, "
                                "updated_unix_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7) ON CONFLICT (map_id, ix, iy) "
                                "DO UPDATE SET score = excluded.score, flagged = excluded.flagged, "
                                "evidence_json = excluded.evidence_json, updated_unix_ms = excluded.updated_unix_ms"));
    s.bind(1, map).bind(2, std::int64_t{validity.key.ix}).bind(3, std::int64_t{validity.key.iy});
    s.bind(4, validity.score).bind(5, std::int64_t{validity.flagged ? 1 : 0}).bind(6, validity.evidence_json);
    s.bind(7, validity.updated_unix_ms != 0 ? validity.updated_unix_ms : now_unix_ms());
    FLEETMAP_RETURN_IF_ERROR(s.run());
    return true;
  });
  return done.status();
}

Result<TileValidity> SqliteTileStore::validity(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT ix, iy, score, flagged, evidence_json, updated_unix_ms "
                                                    "FROM tile_validity WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has never been scored");
  }
  return read_validity_row(s);
}

Result<std::vector<TileValidity>> SqliteTileStore::list_validity(MapId map, bool flagged_only) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT ix, iy, score, flagged, evidence_json, updated_unix_ms "
                                                    "FROM tile_validity WHERE map_id = ?1 AND (?2 = 0 OR flagged = 1) "
                                                    "ORDER BY ix, iy"));
  s.bind(1, map).bind(2, std::int64_t{flagged_only ? 1 : 0});
  std::vector<TileValidity> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    out.push_back(read_validity_row(s));
  }
  return out;
}

// --- mismatch reports ---

namespace {

#define FLEETMAP_REPORT_COLUMNS                                                                            \
  " id, report_uid, ix, iy, robot_id, observed_unix_ms, received_unix_ms, tile_version, points_in_tile,"   \
  " inlier_ratio, unexplained_ratio, free_space_violation_ratio, pose_disagreement_m, pose_std_m, author," \
  " detail_json "

MismatchReport read_report_row(const Statement& s) {
  MismatchReport r;
  r.id = s.column_int64(0);
  r.report_uid = s.column_text(1);
  r.key = {static_cast<std::int32_t>(s.column_int64(2)), static_cast<std::int32_t>(s.column_int64(3))};
  r.robot_id = s.column_text(4);
  r.observed_unix_ms = s.column_int64(5);
  r.received_unix_ms = s.column_int64(6);
  r.tile_version = s.column_int64(7);
  r.points_in_tile = static_cast<std::uint64_t>(s.column_int64(8));
  r.inlier_ratio = s.column_double(9);
  r.unexplained_ratio = s.column_double(10);
  r.free_space_violation_ratio = s.column_double(11);
  r.pose_disagreement_m = s.column_double(12);
  r.pose_std_m = s.column_double(13);
  r.author = s.column_text(14);
  r.detail_json = s.column_text(15);
  return r;
}

}  // namespace

Result<MismatchReport> SqliteTileStore::add_report(MapId map, const MismatchReport& report) {
  FLEETMAP_RETURN_IF_ERROR(validate_report(report));
  return impl_->write<MismatchReport>([&](SqliteDb& db) -> Result<MismatchReport> {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    MismatchReport stored = report;
    stored.received_unix_ms = now_unix_ms();
    {
      FLEETMAP_ASSIGN_OR_RETURN(
          Statement s,
          db.prepare("INSERT INTO mismatch_reports (map_id, report_uid, ix, iy, robot_id, observed_unix_ms, "
                     "received_unix_ms, tile_version, points_in_tile, inlier_ratio, unexplained_ratio, "
                     "free_space_violation_ratio, pose_disagreement_m, pose_std_m, author, detail_json) "
                     "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16) "
                     "ON CONFLICT (map_id, report_uid) DO NOTHING"));
      s.bind(1, map)
          .bind(2, stored.report_uid)
          .bind(3, std::int64_t{stored.key.ix})
          .bind(4, std::int64_t{stored.key.iy});
      s.bind(5, stored.robot_id).bind(6, stored.observed_unix_ms).bind(7, stored.received_unix_ms);
      s.bind(8, stored.tile_version).bind(9, static_cast<std::int64_t>(stored.points_in_tile));
      s.bind(10, stored.inlier_ratio).bind(11, stored.unexplained_ratio).bind(12, stored.free_space_violation_ratio);
      s.bind(13, stored.pose_disagreement_m).bind(14, stored.pose_std_m).bind(15, stored.author);
      s.bind(16, stored.detail_json);
      FLEETMAP_RETURN_IF_ERROR(s.run());
    }
    if (db.changes() == 1) {
      stored.id = db.last_insert_rowid();
      FLEETMAP_RETURN_IF_ERROR(sqlite::list_for_fusion(db, map, stored.key));
      return stored;
    }
    // A retry of a report already stored: hand back the stored one.
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT" FLEETMAP_REPORT_COLUMNS "FROM mismatch_reports "
                                                      "WHERE map_id = ?1 AND report_uid = ?2"));
    s.bind(1, map).bind(2, report.report_uid);
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return Internal("mismatch report neither inserted nor found");
    return read_report_row(s);
  });
}

Result<std::vector<MismatchReport>> SqliteTileStore::list_reports(MapId map, std::int64_t after_id,
                                                                  std::optional<TileKey> key, std::size_t limit) {
  if (key) FLEETMAP_RETURN_IF_ERROR(validate_key(*key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  const auto capped = static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max()));
  auto prepared = key ? db.prepare("SELECT" FLEETMAP_REPORT_COLUMNS
                                   "FROM mismatch_reports WHERE map_id = ?1 "
                                   "AND ix = ?4 AND iy = ?5 AND id > ?2 ORDER BY id LIMIT ?3")
                      : db.prepare("SELECT" FLEETMAP_REPORT_COLUMNS
                                   "FROM mismatch_reports WHERE map_id = ?1 "
                                   "AND id > ?2 ORDER BY id LIMIT ?3");
  if (!prepared.ok()) return prepared.status();
  Statement& s = *prepared;
  s.bind(1, map).bind(2, after_id).bind(3, capped);
  if (key) s.bind(4, std::int64_t{key->ix}).bind(5, std::int64_t{key->iy});
  std::vector<MismatchReport> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    out.push_back(read_report_row(s));
  }
  return out;
}

// --- fusion backlog ---

Result<std::int64_t> SqliteTileStore::fusion_backlog_generation(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT generation FROM tile_fusion_backlog "
                                                            "WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  return row ? s.column_int64(0) : std::int64_t{0};
}

Result<std::vector<TileKey>> SqliteTileStore::list_fusion_backlog(MapId map, std::optional<TileKey> after,
                                                                  std::size_t limit) {
  constexpr std::int64_t kBeforeAnyKey = std::numeric_limits<std::int64_t>::min();
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT ix, iy FROM tile_fusion_backlog WHERE map_id = ?1 "
                                                            "AND (ix, iy) > (?2, ?3) ORDER BY ix, iy LIMIT ?4"));
  s.bind(1, map).bind(2, after ? std::int64_t{after->ix} : kBeforeAnyKey);
  s.bind(3, after ? std::int64_t{after->iy} : kBeforeAnyKey);
  s.bind(4, static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max())));
  std::vector<TileKey> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    out.push_back({static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))});
  }
  return out;
}

Status SqliteTileStore::clear_fusion_backlog(MapId map, TileKey key, std::int64_t generation) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  auto done = impl_->write<bool>([&](SqliteDb& db) -> Result<bool> {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("DELETE FROM tile_fusion_backlog WHERE map_id = ?1 "
                                                      "AND ix = ?2 AND iy = ?3 AND generation = ?4"));
    FLEETMAP_RETURN_IF_ERROR(
        s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, generation).run());
    return true;
  });
  return done.status();
}

// --- tokens ---

namespace {

#define FLEETMAP_TOKEN_COLUMNS " id, name, role, secret_sha256_hex, created_unix_ms, revoked_unix_ms "

Result<ApiToken> read_token_row(const Statement& s) {
  ApiToken t;
  t.id = s.column_int64(0);
  t.name = s.column_text(1);
  const auto role = parse_role(s.column_text(2));
  if (!role) return DataLoss("stored token '" + t.name + "' has an unknown role");
  t.role = *role;
  t.secret_sha256_hex = s.column_text(3);
  t.created_unix_ms = s.column_int64(4);
  t.revoked_unix_ms = s.column_optional_int64(5);
  return t;
}

}  // namespace

Result<ApiToken> SqliteTileStore::add_token(const ApiToken& token) {
  FLEETMAP_RETURN_IF_ERROR(validate_token(token));
  return impl_->write<ApiToken>([&](SqliteDb& db) -> Result<ApiToken> {
    {
      FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT name = ?1 FROM api_tokens "
                                                        "WHERE name = ?1 OR secret_sha256_hex = ?2"));
      s.bind(1, token.name).bind(2, token.secret_sha256_hex);
      FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
      if (row) {
        return AlreadyExists(s.column_int64(0) != 0 ? "a token named '" + token.name + "' already exists"
                                                    : std::string("a token with this secret already exists"));
      }
    }
    ApiToken stored = token;
    if (stored.created_unix_ms == 0) stored.created_unix_ms = now_unix_ms();
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("INSERT INTO api_tokens (name, role, secret_sha256_hex, "
                                                      "created_unix_ms, revoked_unix_ms) VALUES (?1, ?2, ?3, ?4, ?5)"));
    s.bind(1, stored.name).bind(2, to_string(stored.role)).bind(3, stored.secret_sha256_hex);
    FLEETMAP_RETURN_IF_ERROR(s.bind(4, stored.created_unix_ms).bind(5, stored.revoked_unix_ms).run());
    stored.id = db.last_insert_rowid();
    return stored;
  });
}

Result<ApiToken> SqliteTileStore::find_token(const std::string& secret_sha256_hex) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT" FLEETMAP_TOKEN_COLUMNS "FROM api_tokens "
                                                            "WHERE secret_sha256_hex = ?1"));
  s.bind(1, secret_sha256_hex);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("no such API token");
  FLEETMAP_ASSIGN_OR_RETURN(ApiToken token, read_token_row(s));
  if (token.revoked_unix_ms) return NotFound("API token '" + token.name + "' has been revoked");
  return token;
}

Result<std::vector<ApiToken>> SqliteTileStore::list_tokens() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            lease.db().prepare("SELECT" FLEETMAP_TOKEN_COLUMNS "FROM api_tokens ORDER BY id"));
  std::vector<ApiToken> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    FLEETMAP_ASSIGN_OR_RETURN(ApiToken token, read_token_row(s));
    out.push_back(std::move(token));
  }
  return out;
}

Status SqliteTileStore::revoke_token(const std::string& name) {
  auto done = impl_->write<bool>([&](SqliteDb& db) -> Result<bool> {
    // Revoking twice keeps the first revocation time.
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("UPDATE api_tokens SET revoked_unix_ms = "
                                                      "COALESCE(revoked_unix_ms, ?2) WHERE name = ?1"));
    FLEETMAP_RETURN_IF_ERROR(s.bind(1, name).bind(2, now_unix_ms()).run());
    if (db.changes() == 0) return NotFound("no API token named '" + name + "'");
    return true;
  });
  return done.status();
}

}  // namespace fleetmap
