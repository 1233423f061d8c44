// The SQLite tile store's connections (one writer behind a gate, a pool of
// readers) and the row helpers its member functions share. The store's
// members are split by concern: sqlite_tile_store.cpp (open, maps, commits),
// sqlite_tile_store_reads.cpp, sqlite_tile_store_records.cpp (validity,
// reports, fusion backlog, tokens).
#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "storage/internal/sqlite_db.hpp"
#include "storage/internal/sqlite_rows.hpp"
#include "storage/sqlite_tile_store.hpp"

// The columns of a TileVersionInfo, in the order read_version_row expects.
#define FLEETMAP_VERSION_COLUMNS                                                                         \
  " v.ix, v.iy, v.version, v.parent_version, v.author, v.source, v.state, v.created_unix_ms, v.message," \
  " v.point_count, v.content_hash, v.blob_bytes, v.revision, v.rollback_of, v.evidence_json "

namespace fleetmap {
namespace sqlite {

constexpr int kVersionColumnCount = 15;

// The versions `s` yields, in its order.
Result<std::vector<TileVersionInfo>> collect_versions(Statement& s);
// NotFound unless the map exists.
Status require_map(SqliteDb& db, MapId map);
// One version's row; NotFound names the map or the version that is missing.
Result<TileVersionInfo> load_version(SqliteDb& db, MapId map, TileKey key, std::int64_t version);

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

}  // namespace sqlite

struct SqliteTileStore::Impl {
  SqliteStoreOptions options;
  std::chrono::milliseconds lock_timeout{5000};

  sqlite::WriteGate write_gate;  // guards `writer`
  std::unique_ptr<sqlite::SqliteDb> writer;

  std::mutex pool_mutex;
  std::condition_variable pool_cv;
  std::vector<std::unique_ptr<sqlite::SqliteDb>> idle_readers;

  // A read connection borrowed from the pool for the duration of one call.
  class ReaderLease {
   public:
    ReaderLease(Impl* impl, std::unique_ptr<sqlite::SqliteDb> db) : impl_(impl), db_(std::move(db)) {}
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
    sqlite::SqliteDb& db() { return *db_; }

   private:
    Impl* impl_;
    std::unique_ptr<sqlite::SqliteDb> db_;
  };

  Result<ReaderLease> reader() {
    std::unique_lock<std::mutex> lock(pool_mutex);
    if (!pool_cv.wait_for(lock, lock_timeout, [this] { return !idle_readers.empty(); })) {
      return Unavailable("all " + std::to_string(options.read_connections) + " read connections are busy");
    }
    std::unique_ptr<sqlite::SqliteDb> db = std::move(idle_readers.back());
    idle_readers.pop_back();
    return ReaderLease(this, std::move(db));
  }

  Result<sqlite::WriteLease> lock_writer() {
    if (!write_gate.acquire_for(lock_timeout)) {
      return Unavailable("the store's write connection stayed busy for " + std::to_string(lock_timeout.count()) +
                         " ms (a long write batch?); retry");
    }
    return sqlite::WriteLease(&write_gate);
  }

  // Runs `body(db)` inside one IMMEDIATE transaction on the write connection,
  // committing only if it succeeds.
  template <typename T, typename Body>
  Result<T> write(Body&& body) {
    FLEETMAP_ASSIGN_OR_RETURN(auto lock, lock_writer());
    FLEETMAP_ASSIGN_OR_RETURN(sqlite::Transaction txn, sqlite::Transaction::begin(*writer));
    Result<T> result = body(*writer);
    if (!result.ok()) return result;  // txn's destructor rolls back
    FLEETMAP_RETURN_IF_ERROR(txn.commit());
    return result;
  }
};

}  // namespace fleetmap
