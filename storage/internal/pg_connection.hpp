// Thin RAII layer over libpq for the PostgreSQL tile store: one connection
// with its cache of server-side prepared statements, typed parameters sent in
// binary, results read in binary, and a transaction guard that rolls back in
// its destructor. Private to storage/ (no other module includes storage/internal/).
//
// Every SQL text is a compile-time constant; values always travel as bound
// parameters (PQprepare / PQexecPrepared), never spliced into SQL. Results are
// requested in binary so a blob arrives as its raw bytes (no hex bytea
// decoding) and numbers need no text parsing.
//
// Thread safety: a PgConnection belongs to one thread at a time (the pool
// hands connections out under a lock).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "storage/status.hpp"

struct pg_conn;
struct pg_result;

namespace fleetmap::pg {

// Parameters of one statement, each with its type OID and binary value.
class Params {
 public:
  Params& add(std::int64_t value);
  Params& add(std::int32_t value) { return add(std::int64_t{value}); }
  Params& add(double value);
  Params& add(bool value);
  Params& add(std::string_view text);  // text
  Params& add(const char* text) { return add(std::string_view(text)); }
  Params& add(const std::string& text) { return add(std::string_view(text)); }
  Params& add_bytea(std::string_view bytes);
  Params& add(const std::optional<std::int64_t>& value);
  Params& add_null_int64();
  Params& add(const std::optional<std::string>& text);  // text or NULL

  std::size_t size() const { return types_.size(); }
  const std::vector<unsigned>& types() const { return types_; }
  // Pointers into the stored values; valid until the next add().
  void views(std::vector<const char*>& values, std::vector<int>& lengths, std::vector<int>& formats) const;

 private:
  void push(unsigned oid, std::string bytes, bool is_null);
  std::vector<unsigned> types_;
  std::vector<std::string> values_;
  std::vector<bool> nulls_;
};

// A finished query's rows (binary format). Accessors check the column type
// and null-ness; a mismatch is a programming error caught by assert in debug
// builds and read as 0 / "" otherwise.
class Rows {
 public:
  explicit Rows(pg_result* result);
  Rows(Rows&& other) noexcept;
  Rows& operator=(Rows&&) = delete;
  Rows(const Rows&) = delete;
  ~Rows();

  int size() const;
  bool empty() const { return size() == 0; }
  // Rows touched by an INSERT / UPDATE / DELETE without RETURNING.
  std::int64_t affected() const;

  bool is_null(int row, int col) const;
  std::int64_t int64(int row, int col) const;
  std::optional<std::int64_t> optional_int64(int row, int col) const;
  double float64(int row, int col) const;
  bool boolean(int row, int col) const;
  std::string text(int row, int col) const;  // text or bytea: the raw bytes

 private:
  pg_result* result_;
};

struct ConnectOptions {
  std::string uri;             // postgresql://... or a libpq key=value string
  std::string schema;          // search_path for every statement; empty: the server default
  int lock_timeout_ms = 5000;  // waiting longer for a row lock fails with kUnavailable
  int connect_timeout_s = 10;
};

class PgConnection {
 public:
  static Result<std::unique_ptr<PgConnection>> connect(const ConnectOptions& options);
  ~PgConnection();
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  // Runs `sql` (prepared once per connection, then reused) with `params`.
  Result<Rows> query(const char* sql, const Params& params = Params());
  // Simple-protocol execution of constant SQL without parameters (DDL,
  // BEGIN/COMMIT, several statements in one string).
  Status exec(const char* sql);

  // False once the server connection is lost: the pool then drops it.
  bool healthy() const;
  // True while a transaction is open (or failed and awaiting ROLLBACK).
  bool in_transaction() const;
  // True when a statement failed inside the open transaction.
  bool transaction_failed() const;

 private:
  explicit PgConnection(pg_conn* conn) : conn_(conn) {}
  Result<std::string> prepared_name(const char* sql, const Params& params);
  pg_conn* conn_;
  std::unordered_map<std::string, std::string> prepared_;  // SQL -> statement name
};

// BEGIN ... COMMIT on one connection; the destructor rolls back unless
// commit() succeeded. Never throws.
class Transaction {
 public:
  static Result<Transaction> begin(PgConnection& conn);
  Transaction(Transaction&& other) noexcept;
  Transaction& operator=(Transaction&&) = delete;
  ~Transaction();
  Status commit();
  void rollback();  // idempotent

 private:
  explicit Transaction(PgConnection* conn) : conn_(conn) {}
  PgConnection* conn_;
};

// A SAVEPOINT inside an open transaction: release() keeps its writes, the
// destructor rolls back to it otherwise (the outer transaction carries on).
class Savepoint {
 public:
  static Result<Savepoint> begin(PgConnection& conn);
  Savepoint(Savepoint&& other) noexcept;
  Savepoint& operator=(Savepoint&&) = delete;
  ~Savepoint();
  Status release();

 private:
  explicit Savepoint(PgConnection* conn) : conn_(conn) {}
  PgConnection* conn_;
};

}  // namespace fleetmap::pg
