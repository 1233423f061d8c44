// Thin RAII layer over the SQLite C API for the SQLite tile store: one
// connection with its cache of prepared statements, a borrowed statement that
// resets itself, and a transaction guard that rolls back in its destructor.
// Private to storage/ (no other module includes storage/internal/).
//
// Every SQL text here is a compile-time constant; values always travel as
// bound parameters, never spliced into SQL.
//
// Thread safety: a SqliteDb and its statements belong to one thread at a time
// (the store hands connections out under a lock).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "storage/status.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace fleetmap::sqlite {

// Maps an SQLite result code onto a Status code: BUSY/LOCKED -> kUnavailable,
// CORRUPT/NOTADB -> kDataLoss, FULL (disk) -> kUnavailable, TOOBIG -> kResourceExhausted, CONSTRAINT ->
// kFailedPrecondition, CANTOPEN/PERM/READONLY -> kPermissionDenied or kUnavailable, else kInternal.
Status status_from_sqlite(int rc, const std::string& what, sqlite3* db);

class SqliteDb;

// A cached prepared statement borrowed from its connection. Binding is by
// 1-based index, as in SQLite. Destruction resets it and clears bindings, so
// the next borrower starts clean and no read snapshot is held open.
class Statement {
 public:
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&&) = delete;
  Statement(const Statement&) = delete;
  ~Statement();

  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view text);  // TEXT
  Statement& bind(int index, const char* text) { return bind(index, std::string_view(text)); }
  Statement& bind_blob(int index, std::string_view bytes);
  Statement& bind_null(int index);
  Statement& bind(int index, const std::optional<std::int64_t>& value) {
    return value ? bind(index, *value) : bind_null(index);
  }

  // Steps once: true when a row is ready, false when done. A failed bind
  // surfaces here.
  Result<bool> step();
  // Steps a statement that returns no rows (INSERT / UPDATE / DELETE).
  Status run();

  std::int64_t column_int64(int col) const;
  double column_double(int col) const;
  std::string column_text(int col) const;
  std::string column_blob(int col) const;
  bool column_is_null(int col) const;
  std::optional<std::int64_t> column_optional_int64(int col) const;

 private:
  friend class SqliteDb;
  Statement(SqliteDb* db, sqlite3_stmt* stmt, bool* borrowed) : db_(db), stmt_(stmt), borrowed_(borrowed) {}
  void note_bind(int rc, int index);

  SqliteDb* db_;
  sqlite3_stmt* stmt_;
  bool* borrowed_;  // the cache entry's flag: one borrower at a time
  int bind_error_ = 0;  // first failed bind's result code
  int bind_error_index_ = 0;
};

struct OpenOptions {
  bool create = true;       // create the file if it does not exist
  bool query_only = false;  // a reader: refuses any write
  int busy_timeout_ms = 5000;
};

class SqliteDb {
 public:
  static Result<std::unique_ptr<SqliteDb>> open(const std::string& path, const OpenOptions& options);
  ~SqliteDb();
  SqliteDb(const SqliteDb&) = delete;
  SqliteDb& operator=(const SqliteDb&) = delete;

  // Runs SQL without parameters (schema, pragmas, BEGIN/COMMIT), possibly
  // several statements.
  Status exec(const char* sql);
  // A prepared statement from the cache (prepared on first use). `sql` must
  // be a string with static storage: it is the cache key. kInternal if the
  // same statement is still borrowed (a nested use would reset it mid-read).
  Result<Statement> prepare(const char* sql);
  // Runs a pragma / query returning a single text value.
  Result<std::string> query_text(const char* sql);

  // False once SQLite has ended the transaction on its own (it rolls back
  // the whole transaction after some errors, e.g. SQLITE_FULL or IOERR).
  bool in_transaction() const;
  std::int64_t last_insert_rowid() const;
  int changes() const;
  sqlite3* handle() const { return db_; }
  const std::string& path() const { return path_; }

 private:
  SqliteDb(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_;
  std::string path_;
  struct CachedStatement {
    sqlite3_stmt* stmt = nullptr;
    bool borrowed = false;
  };
  // Node-based: entries never move, so a Statement may point at its flag.
  std::unordered_map<const char*, CachedStatement> cache_;
};

// BEGIN IMMEDIATE ... COMMIT, rolled back by the destructor unless committed.
// IMMEDIATE takes the write lock up front, so a transaction never fails half
// way with SQLITE_BUSY on its first write (it waits busy_timeout instead).
class Transaction {
 public:
  static Result<Transaction> begin(SqliteDb& db);
  Transaction(Transaction&& other) noexcept : db_(other.db_) { other.db_ = nullptr; }
  Transaction& operator=(Transaction&&) = delete;
  ~Transaction();  // never throws: a failed ROLLBACK leaves SQLite to roll back on close

  Status commit();

 private:
  explicit Transaction(SqliteDb* db) : db_(db) {}
  SqliteDb* db_;  // null once committed or rolled back
};

// SAVEPOINT inside an open transaction (one commit inside a batch): released
// on success, rolled back (to where it started) by the destructor otherwise.
class Savepoint {
 public:
  static Result<Savepoint> begin(SqliteDb& db);
  Savepoint(Savepoint&& other) noexcept : db_(other.db_) { other.db_ = nullptr; }
  Savepoint& operator=(Savepoint&&) = delete;
  ~Savepoint();

  Status release();

 private:
  explicit Savepoint(SqliteDb* db) : db_(db) {}
  SqliteDb* db_;
};

}  // namespace fleetmap::sqlite
