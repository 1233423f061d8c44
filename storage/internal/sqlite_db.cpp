#include "storage/internal/sqlite_db.hpp"

#include <sqlite3.h>

namespace fleetmap::sqlite {

Status status_from_sqlite(int rc, const std::string& what, sqlite3* db) {
  std::string message = "sqlite: " + what + ": " + sqlite3_errstr(rc);
  if (db != nullptr && sqlite3_errcode(db) != SQLITE_OK) {
    const char* detail = sqlite3_errmsg(db);
    if (detail != nullptr && message.find(detail) == std::string::npos) message += " (" + std::string(detail) + ")";
  }
  switch (rc & 0xFF) {  // primary code; extended codes keep it in the low byte
    case SQLITE_BUSY:
    case SQLITE_LOCKED: return Unavailable(message + "; the database is busy, retry");
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB: return DataLoss(message);
    // A full disk is the server's condition, not the request's: retry later
    // (503), unlike a value too big for SQLite (the request's, 413).
    case SQLITE_FULL: return Unavailable(message + "; the disk is full, retry later");
    case SQLITE_TOOBIG: return ResourceExhausted(message);
    case SQLITE_CONSTRAINT: return FailedPrecondition(message);
    case SQLITE_PERM:
    case SQLITE_READONLY:
    case SQLITE_AUTH: return PermissionDenied(message);
    case SQLITE_CANTOPEN:
    case SQLITE_IOERR: return Unavailable(message);
    default: return Internal(message);
  }
}

// --- Statement ---

Statement::Statement(Statement&& other) noexcept
    : db_(other.db_),
      stmt_(other.stmt_),
      borrowed_(other.borrowed_),
      bind_error_(other.bind_error_),
      bind_error_index_(other.bind_error_index_) {
  other.stmt_ = nullptr;
  other.borrowed_ = nullptr;
}

Statement::~Statement() {
  if (stmt_ != nullptr) {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  if (borrowed_ != nullptr) *borrowed_ = false;
}

void Statement::note_bind(int rc, int index) {
  if (rc != SQLITE_OK && bind_error_ == 0) {
    bind_error_ = rc;
    bind_error_index_ = index;
  }
}

Statement& Statement::bind(int index, std::int64_t value) {
  note_bind(sqlite3_bind_int64(stmt_, index, value), index);
  return *this;
}
Statement& Statement::bind(int index, double value) {
  note_bind(sqlite3_bind_double(stmt_, index, value), index);
  return *this;
}
Statement& Statement::bind(int index, std::string_view text) {
  // SQLITE_TRANSIENT: SQLite copies, so the caller's buffer may die before step().
  note_bind(sqlite3_bind_text64(stmt_, index, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8), index);
  return *this;
}
Statement& Statement::bind_blob(int index, std::string_view bytes) {
  // A zero-length blob must still be a BLOB, not NULL: zeroblob(0) when empty.
  const int rc = bytes.empty() ? sqlite3_bind_zeroblob(stmt_, index, 0)
                               : sqlite3_bind_blob64(stmt_, index, bytes.data(), bytes.size(), SQLITE_TRANSIENT);
  note_bind(rc, index);
  return *this;
}
Statement& Statement::bind_null(int index) {
  note_bind(sqlite3_bind_null(stmt_, index), index);
  return *this;
}

Result<bool> Statement::step() {
  if (bind_error_ != 0) {
    return status_from_sqlite(bind_error_, "binding parameter " + std::to_string(bind_error_index_), db_->handle());
  }
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return status_from_sqlite(rc, std::string("running \"") + sqlite3_sql(stmt_) + "\"", db_->handle());
}

Status Statement::run() {
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, step());
  (void)row;  // statements run this way return no rows (or ignore them)
  return Status::Ok();
}

std::int64_t Statement::column_int64(int col) const { return sqlite3_column_int64(stmt_, col); }
double Statement::column_double(int col) const { return sqlite3_column_double(stmt_, col); }
std::string Statement::column_text(int col) const {
  const auto* text = sqlite3_column_text(stmt_, col);
  const int size = sqlite3_column_bytes(stmt_, col);  // after _text: the size of the text form
  return text == nullptr ? std::string() : std::string(reinterpret_cast<const char*>(text), static_cast<std::size_t>(size));
}
std::string Statement::column_blob(int col) const {
  const void* data = sqlite3_column_blob(stmt_, col);
  const int size = sqlite3_column_bytes(stmt_, col);
  return data == nullptr ? std::string() : std::string(static_cast<const char*>(data), static_cast<std::size_t>(size));
}
bool Statement::column_is_null(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
std::optional<std::int64_t> Statement::column_optional_int64(int col) const {
  if (column_is_null(col)) return std::nullopt;
  return column_int64(col);
}

// --- SqliteDb ---

Result<std::unique_ptr<SqliteDb>> SqliteDb::open(const std::string& path, const OpenOptions& options) {
  if (path.empty()) return InvalidArgument("sqlite: empty database path");
  sqlite3* raw = nullptr;
  // NOMUTEX: each connection is used by one thread at a time (the store's
  // locking guarantees it), so SQLite's own per-connection mutex is waste.
  const int flags = SQLITE_OPEN_READWRITE | (options.create ? SQLITE_OPEN_CREATE : 0) | SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, flags, nullptr);
  std::unique_ptr<SqliteDb> db(new SqliteDb(raw, path));  // owns raw even when open failed
  if (rc != SQLITE_OK) return status_from_sqlite(rc, "opening " + path, raw);
  sqlite3_extended_result_codes(raw, 1);
  sqlite3_busy_timeout(raw, options.busy_timeout_ms);
  // Foreign keys are per connection and off by default in SQLite.
  FLEETMAP_RETURN_IF_ERROR(db->exec("PRAGMA foreign_keys = ON"));
  if (options.query_only) FLEETMAP_RETURN_IF_ERROR(db->exec("PRAGMA query_only = ON"));
  return db;
}

SqliteDb::~SqliteDb() {
  for (auto& [sql, entry] : cache_) sqlite3_finalize(entry.stmt);
  sqlite3_close_v2(db_);  // null-safe
}

Status SqliteDb::exec(const char* sql) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &error);
  if (rc == SQLITE_OK) return Status::Ok();
  std::string what = std::string("executing \"") + std::string(sql).substr(0, 80) + "\"";
  if (error != nullptr) {
    what += ": " + std::string(error);
    sqlite3_free(error);
  }
  return status_from_sqlite(rc, what, db_);
}

Result<Statement> SqliteDb::prepare(const char* sql) {
  auto it = cache_.find(sql);
  if (it == cache_.end()) {
    sqlite3_stmt* stmt = nullptr;
    const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
    if (rc != SQLITE_OK) return status_from_sqlite(rc, std::string("preparing \"") + sql + "\"", db_);
    it = cache_.emplace(sql, CachedStatement{stmt, false}).first;
  }
  if (it->second.borrowed) return Internal(std::string("sqlite: statement already in use: \"") + sql + "\"");
  it->second.borrowed = true;
  return Statement(this, it->second.stmt, &it->second.borrowed);
}

Result<std::string> SqliteDb::query_text(const char* sql) {
  FLEETMAP_ASSIGN_OR_RETURN(Statement stmt, prepare(sql));
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, stmt.step());
  if (!row) return Internal(std::string("sqlite: no result from \"") + sql + "\"");
  return stmt.column_text(0);
}

bool SqliteDb::in_transaction() const { return sqlite3_get_autocommit(db_) == 0; }
std::int64_t SqliteDb::last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }
int SqliteDb::changes() const { return sqlite3_changes(db_); }

// --- Transaction / Savepoint ---

Result<Transaction> Transaction::begin(SqliteDb& db) {
  FLEETMAP_RETURN_IF_ERROR(db.exec("BEGIN IMMEDIATE"));
  return Transaction(&db);
}

Transaction::~Transaction() {
  if (db_ != nullptr) {
    // Only fails if no transaction is open (SQLite already rolled back after
    // an I/O error): nothing left to undo either way.
    (void)db_->exec("ROLLBACK");
  }
}

Status Transaction::commit() {
  if (db_ == nullptr) return FailedPrecondition("sqlite: transaction already finished");
  Status status = db_->exec("COMMIT");
  if (status.ok()) db_ = nullptr;  // on failure the destructor rolls back
  return status;
}

Result<Savepoint> Savepoint::begin(SqliteDb& db) {
  FLEETMAP_RETURN_IF_ERROR(db.exec("SAVEPOINT fleetmap_write"));
  return Savepoint(&db);
}

Savepoint::~Savepoint() {
  if (db_ != nullptr) {
    // ROLLBACK TO undoes the savepoint's writes but keeps it on the stack;
    // RELEASE then pops it, leaving the outer transaction as it was.
    (void)db_->exec("ROLLBACK TO fleetmap_write");
    (void)db_->exec("RELEASE fleetmap_write");
  }
}

Status Savepoint::release() {
  if (db_ == nullptr) return FailedPrecondition("sqlite: savepoint already finished");
  Status status = db_->exec("RELEASE fleetmap_write");
  if (status.ok()) db_ = nullptr;
  return status;
}

}  // namespace fleetmap::sqlite
