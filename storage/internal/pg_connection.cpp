#include "storage/internal/pg_connection.hpp"

#include <libpq-fe.h>

#include <cassert>
#include <cstring>
#include <utility>

namespace fleetmap::pg {
namespace {

// Type OIDs from PostgreSQL's pg_type.dat (stable across versions).
constexpr unsigned kBoolOid = 16;
constexpr unsigned kByteaOid = 17;
constexpr unsigned kInt8Oid = 20;
constexpr unsigned kInt2Oid = 21;
constexpr unsigned kInt4Oid = 23;
constexpr unsigned kTextOid = 25;
constexpr unsigned kFloat4Oid = 700;
constexpr unsigned kFloat8Oid = 701;
constexpr unsigned kVarcharOid = 1043;

std::string big_endian(std::uint64_t v, int bytes) {
  std::string out(static_cast<std::size_t>(bytes), '\0');
  for (int i = bytes - 1; i >= 0; --i) {
    out[static_cast<std::size_t>(i)] = static_cast<char>(v & 0xffu);
    v >>= 8;
  }
  return out;
}

std::uint64_t read_big_endian(const char* p, int bytes) {
  std::uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

std::string error_text(const PGresult* result, const PGconn* conn) {
  const char* primary = result != nullptr ? PQresultErrorField(result, PG_DIAG_MESSAGE_PRIMARY) : nullptr;
  std::string text = primary != nullptr ? primary : PQerrorMessage(conn);
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

// Maps a SQLSTATE onto a Status code (PostgreSQL manual, appendix A).
Status status_from_result(const PGresult* result, const PGconn* conn, const std::string& what) {
  const char* state = result != nullptr ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  const std::string sqlstate = state != nullptr ? state : "";
  const std::string message =
      "postgresql: " + what + ": " + error_text(result, conn) + (sqlstate.empty() ? "" : " [" + sqlstate + "]");
  if (sqlstate.empty() || PQstatus(conn) != CONNECTION_OK) return Unavailable(message);
  const std::string cls = sqlstate.substr(0, 2);
  if (sqlstate == "40001" || sqlstate == "40P01") return Aborted(message);      // serialization failure, deadlock
  if (sqlstate == "55P03" || sqlstate == "57014") return Unavailable(message);  // lock timeout, statement cancelled
  if (sqlstate == "23505") return AlreadyExists(message);
  if (cls == "23") return FailedPrecondition(message);  // other integrity constraints
  if (cls == "22") return InvalidArgument(message);     // data exceptions (e.g. a NUL byte in text)
  if (cls == "08" || cls == "57") return Unavailable(message);
  // Insufficient resources (disk full, out of memory, too many connections):
  // the server's condition, retry later.
  if (cls == "53") return Unavailable(message);
  if (cls == "28") return Unauthenticated(message);
  if (sqlstate == "42501") return PermissionDenied(message);
  if (sqlstate == "XX001" || sqlstate == "XX002") return DataLoss(message);
  return Internal(message);
}

bool is_ok(const PGresult* result) {
  const ExecStatusType s = PQresultStatus(result);
  return s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK;
}

}  // namespace

// --- Params ---

void Params::push(unsigned oid, std::string bytes, bool is_null) {
  types_.push_back(oid);
  values_.push_back(std::move(bytes));
  nulls_.push_back(is_null);
}

Params& Params::add(std::int64_t value) {
  push(kInt8Oid, big_endian(static_cast<std::uint64_t>(value), 8), false);
  return *this;
}

Params& Params::add(double value) {
  std::uint64_t bits = 0;
  static_assert(sizeof bits == sizeof value, "IEEE double");
  std::memcpy(&bits, &value, sizeof bits);
  push(kFloat8Oid, big_endian(bits, 8), false);
  return *this;
}

Params& Params::add(bool value) {
  push(kBoolOid, std::string(1, value ? '\1' : '\0'), false);
  return *this;
}

Params& Params::add(std::string_view text) {
  push(kTextOid, std::string(text), false);
  return *this;
}

Params& Params::add_bytea(std::string_view bytes) {
  push(kByteaOid, std::string(bytes), false);
  return *this;
}

Params& Params::add(const std::optional<std::int64_t>& value) { return value ? add(*value) : add_null_int64(); }

Params& Params::add(const std::optional<std::string>& text) {
  if (text) return add(std::string_view(*text));
  push(kTextOid, std::string(), true);
  return *this;
}

Params& Params::add_null_int64() {
  push(kInt8Oid, std::string(), true);
  return *this;
}

void Params::views(std::vector<const char*>& values, std::vector<int>& lengths, std::vector<int>& formats) const {
  values.resize(values_.size());
  lengths.resize(values_.size());
  formats.assign(values_.size(), 1);  // binary, every parameter
  for (std::size_t i = 0; i < values_.size(); ++i) {
    values[i] = nulls_[i] ? nullptr : values_[i].data();
    lengths[i] = static_cast<int>(values_[i].size());
  }
}

// --- Rows ---

Rows::Rows(pg_result* result) : result_(result) {}
Rows::Rows(Rows&& other) noexcept : result_(std::exchange(other.result_, nullptr)) {}
Rows::~Rows() {
  if (result_ != nullptr) PQclear(result_);
}

int Rows::size() const { return PQntuples(result_); }

std::int64_t Rows::affected() const {
  const char* n = PQcmdTuples(result_);
  return (n == nullptr || *n == '\0') ? 0 : std::stoll(n);
}

bool Rows::is_null(int row, int col) const { return PQgetisnull(result_, row, col) != 0; }

std::int64_t Rows::int64(int row, int col) const {
  if (is_null(row, col)) return 0;
  const char* p = PQgetvalue(result_, row, col);
  switch (PQftype(result_, col)) {
    case kInt8Oid: return static_cast<std::int64_t>(read_big_endian(p, 8));
    case kInt4Oid: return static_cast<std::int32_t>(read_big_endian(p, 4));
    case kInt2Oid: return static_cast<std::int16_t>(read_big_endian(p, 2));
    default: assert(false && "column is not an integer"); return 0;
  }
}

std::optional<std::int64_t> Rows::optional_int64(int row, int col) const {
  if (is_null(row, col)) return std::nullopt;
  return int64(row, col);
}

double Rows::float64(int row, int col) const {
  if (is_null(row, col)) return 0.0;
  const char* p = PQgetvalue(result_, row, col);
  if (PQftype(result_, col) == kFloat4Oid) {
    const auto bits = static_cast<std::uint32_t>(read_big_endian(p, 4));
    float f = 0.0f;
    std::memcpy(&f, &bits, sizeof f);
    return static_cast<double>(f);
  }
  assert(PQftype(result_, col) == kFloat8Oid && "column is not a float8");
  const std::uint64_t bits = read_big_endian(p, 8);
  double d = 0.0;
  std::memcpy(&d, &bits, sizeof d);
  return d;
}

bool Rows::boolean(int row, int col) const {
  if (is_null(row, col)) return false;
  assert(PQftype(result_, col) == kBoolOid && "column is not a boolean");
  return PQgetvalue(result_, row, col)[0] != 0;
}

std::string Rows::text(int row, int col) const {
  if (is_null(row, col)) return std::string();
  assert((PQftype(result_, col) == kTextOid || PQftype(result_, col) == kByteaOid ||
          PQftype(result_, col) == kVarcharOid) &&
         "column is not text or bytea");
  return std::string(PQgetvalue(result_, row, col), static_cast<std::size_t>(PQgetlength(result_, row, col)));
}

// --- PgConnection ---

Result<std::unique_ptr<PgConnection>> PgConnection::connect(const ConnectOptions& options) {
  if (options.uri.empty()) return InvalidArgument("postgresql: empty connection URI");
  // The URI goes to libpq as "dbname" with expand_dbname, so every URI or
  // key=value parameter works; our own settings follow and win.
  const std::string timeout = std::to_string(options.connect_timeout_s);
  const char* keys[] = {"dbname", "connect_timeout", "application_name", nullptr};
  const char* values[] = {options.uri.c_str(), timeout.c_str(), "fleetmap", nullptr};
  PGconn* conn = PQconnectdbParams(keys, values, 1);
  if (conn == nullptr) return ResourceExhausted("postgresql: out of memory creating a connection");
  std::unique_ptr<PgConnection> out(new PgConnection(conn));
  if (PQstatus(conn) != CONNECTION_OK) {
    std::string why = PQerrorMessage(conn);
    while (!why.empty() && (why.back() == '\n' || why.back() == ' ')) why.pop_back();
    return Unavailable("postgresql: cannot connect: " + why);
  }
  // Settings for the whole session, as constants or escaped identifiers.
  std::string setup =
      "SET lock_timeout = " + std::to_string(options.lock_timeout_ms) + "; SET client_min_messages = warning";
  if (!options.schema.empty()) {
    char* quoted = PQescapeIdentifier(conn, options.schema.c_str(), options.schema.size());
    if (quoted == nullptr) return InvalidArgument("postgresql: invalid schema name '" + options.schema + "'");
    setup += "; SET search_path TO ";
    setup += quoted;
    PQfreemem(quoted);
  }
  FLEETMAP_RETURN_IF_ERROR(out->exec(setup.c_str()));
  return out;
}

PgConnection::~PgConnection() { PQfinish(conn_); }

bool PgConnection::healthy() const { return PQstatus(conn_) == CONNECTION_OK; }

bool PgConnection::in_transaction() const {
  const PGTransactionStatusType s = PQtransactionStatus(conn_);
  return s == PQTRANS_INTRANS || s == PQTRANS_INERROR || s == PQTRANS_ACTIVE;
}

bool PgConnection::transaction_failed() const { return PQtransactionStatus(conn_) == PQTRANS_INERROR; }

Status PgConnection::exec(const char* sql) {
  PGresult* result = PQexec(conn_, sql);
  Rows rows(result);  // clears it
  if (result == nullptr || !is_ok(result)) return status_from_result(result, conn_, "executing SQL");
  return Status::Ok();
}

Result<std::string> PgConnection::prepared_name(const char* sql, const Params& params) {
  auto it = prepared_.find(sql);
  if (it != prepared_.end()) return it->second;
  std::string name = "fm" + std::to_string(prepared_.size() + 1);
  PGresult* result = PQprepare(conn_, name.c_str(), sql, static_cast<int>(params.size()),
                               reinterpret_cast<const Oid*>(params.types().data()));
  Rows rows(result);
  if (result == nullptr || !is_ok(result)) return status_from_result(result, conn_, "preparing statement");
  prepared_.emplace(sql, name);
  return name;
}

Result<Rows> PgConnection::query(const char* sql, const Params& params) {
  static_assert(sizeof(Oid) == sizeof(unsigned), "Oid is an unsigned int");
  FLEETMAP_ASSIGN_OR_RETURN(const std::string name, prepared_name(sql, params));
  std::vector<const char*> values;
  std::vector<int> lengths;
  std::vector<int> formats;
  params.views(values, lengths, formats);
  PGresult* result = PQexecPrepared(conn_, name.c_str(), static_cast<int>(params.size()), values.data(), lengths.data(),
                                    formats.data(), /*resultFormat=*/1);
  Rows rows(result);
  if (result == nullptr || !is_ok(result)) return status_from_result(result, conn_, "running statement");
  return rows;
}

// --- Transaction / Savepoint ---

Result<Transaction> Transaction::begin(PgConnection& conn) {
  FLEETMAP_RETURN_IF_ERROR(conn.exec("BEGIN"));
  return Transaction(&conn);
}

Transaction::Transaction(Transaction&& other) noexcept : conn_(std::exchange(other.conn_, nullptr)) {}
Transaction::~Transaction() { rollback(); }

Status Transaction::commit() {
  if (conn_ == nullptr) return FailedPrecondition("postgresql: transaction already ended");
  // COMMIT of a failed transaction "succeeds" by rolling back: refuse it.
  Status status = conn_->transaction_failed()
                      ? Aborted("postgresql: the transaction failed earlier and was rolled back")
                      : conn_->exec("COMMIT");
  if (status.ok() && conn_->in_transaction()) status = Internal("postgresql: COMMIT left the transaction open");
  if (!status.ok()) {
    rollback();
    return status;
  }
  conn_ = nullptr;
  return status;
}

void Transaction::rollback() {
  if (conn_ == nullptr) return;
  if (conn_->healthy() && conn_->in_transaction()) (void)conn_->exec("ROLLBACK");
  conn_ = nullptr;
}

Result<Savepoint> Savepoint::begin(PgConnection& conn) {
  FLEETMAP_RETURN_IF_ERROR(conn.exec("SAVEPOINT fleetmap_sp"));
  return Savepoint(&conn);
}

Savepoint::Savepoint(Savepoint&& other) noexcept : conn_(std::exchange(other.conn_, nullptr)) {}

Savepoint::~Savepoint() {
  if (conn_ != nullptr && conn_->healthy()) {
    (void)conn_->exec("ROLLBACK TO SAVEPOINT fleetmap_sp; RELEASE SAVEPOINT fleetmap_sp");
  }
}

Status Savepoint::release() {
  if (conn_ == nullptr) return FailedPrecondition("postgresql: savepoint already ended");
  Status status = conn_->exec("RELEASE SAVEPOINT fleetmap_sp");
  if (status.ok()) conn_ = nullptr;
  return status;
}

}  // namespace fleetmap::pg
