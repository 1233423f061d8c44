#include "api/report_uploader.hpp"

#include <sqlite3.h>

#include <array>
#include <chrono>
#include <fstream>
#include <unordered_set>
#include <vector>

#include "api/json_io.hpp"

namespace fleetmap::api {
namespace {

Status sqlite_error(sqlite3* db, const std::string& what) {
  return Unavailable("report queue: " + what + ": " + (db ? sqlite3_errmsg(db) : "no database"));
}

Status exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string message = err ? err : "unknown error";
    sqlite3_free(err);
    return Unavailable(std::string("report queue: ") + message);
  }
  return Status::Ok();
}

// Finalizes a statement on every path out of a scope.
struct Statement {
  sqlite3_stmt* stmt = nullptr;
  ~Statement() { sqlite3_finalize(stmt); }
};

Result<std::string> random_uid() {
  std::array<unsigned char, 16> bytes{};
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  if (!urandom.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()))) {
    return Unavailable("cannot read /dev/urandom");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (const unsigned char b : bytes) {
    out.push_back(kHex[b >> 4]);
    out.push_back(kHex[b & 15]);
  }
  return out;
}

std::int64_t now_unix_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

Result<std::unique_ptr<ReportUploader>> ReportUploader::open(ReportUploaderSettings settings) {
  if (settings.queue_path.empty()) return InvalidArgument("report queue path is required");
  if (settings.map_name.empty()) return InvalidArgument("map name is required");
  if (settings.batch_size == 0 || settings.batch_size > 1000) return InvalidArgument("batch_size must be in [1, 1000]");
  HttpTransportSettings transport_settings;
  transport_settings.server_url = settings.server_url;
  transport_settings.token = settings.token;
  transport_settings.connect_timeout_s = settings.connect_timeout_s;
  transport_settings.request_timeout_s = settings.request_timeout_s;
  transport_settings.max_attempts = 1;  // the queue itself is the retry
  FLEETMAP_ASSIGN_OR_RETURN(auto transport, HttpTransport::create(transport_settings));

  sqlite3* db = nullptr;
  if (sqlite3_open_v2(settings.queue_path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
      SQLITE_OK) {
    Status status = sqlite_error(db, "open '" + settings.queue_path + "'");
    sqlite3_close(db);
    return status;
  }
  sqlite3_busy_timeout(db, 5000);
  // synchronous=FULL: enqueue() returns only after the row is on disk.
  const Status schema = exec(db,
                             "PRAGMA journal_mode=WAL;"
                             "PRAGMA synchronous=FULL;"
                             "CREATE TABLE IF NOT EXISTS outbox ("
                             "  seq INTEGER PRIMARY KEY AUTOINCREMENT,"
                             "  report_uid TEXT NOT NULL UNIQUE,"
                             "  body TEXT NOT NULL,"
                             "  enqueued_unix_ms INTEGER NOT NULL);"
                             "CREATE TABLE IF NOT EXISTS rejected ("
                             "  report_uid TEXT PRIMARY KEY,"
                             "  body TEXT NOT NULL,"
                             "  reason TEXT NOT NULL,"
                             "  rejected_unix_ms INTEGER NOT NULL);");
  if (!schema.ok()) {
    sqlite3_close(db);
    return schema;
  }
  return std::unique_ptr<ReportUploader>(new ReportUploader(std::move(settings), db, std::move(transport)));
}

ReportUploader::ReportUploader(ReportUploaderSettings settings, sqlite3* db, std::unique_ptr<HttpTransport> transport)
    : settings_(std::move(settings)), db_(db), transport_(std::move(transport)) {}

ReportUploader::~ReportUploader() {
  stop();
  sqlite3_close(db_);
}

Result<std::string> ReportUploader::enqueue(MismatchReport report) {
  if (report.report_uid.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(report.report_uid, random_uid());
  }
  nlohmann::json body = to_json(report);
  // Store-assigned fields are not the robot's to send.
  body.erase("id");
  body.erase("received_unix_ms");
  body.erase("author");
  // Same rules as the server: a report that would be refused is refused now.
  FLEETMAP_RETURN_IF_ERROR(report_from_json(body).status());
  const std::string text = dump_json(body);
  {
    std::lock_guard<std::mutex> lock(db_mutex_);
    Statement st;
    if (sqlite3_prepare_v2(db_, "INSERT OR IGNORE INTO outbox(report_uid, body, enqueued_unix_ms) VALUES (?, ?, ?)",
                           -1, &st.stmt, nullptr) != SQLITE_OK) {
      return sqlite_error(db_, "prepare insert");
    }
    sqlite3_bind_text(st.stmt, 1, report.report_uid.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st.stmt, 2, text.c_str(), static_cast<int>(text.size()), SQLITE_TRANSIENT);
    sqlite3_bind_int64(st.stmt, 3, now_unix_ms());
    if (sqlite3_step(st.stmt) != SQLITE_DONE) return sqlite_error(db_, "insert");
  }
  enqueued_.fetch_add(1);
  {
    std::lock_guard<std::mutex> lock(loop_mutex_);
    wake_ = true;
  }
  loop_cv_.notify_all();
  return report.report_uid;
}

Result<std::size_t> ReportUploader::pending() {
  std::lock_guard<std::mutex> lock(db_mutex_);
  Statement st;
  if (sqlite3_prepare_v2(db_, "SELECT COUNT(*) FROM outbox", -1, &st.stmt, nullptr) != SQLITE_OK) {
    return sqlite_error(db_, "prepare count");
  }
  if (sqlite3_step(st.stmt) != SQLITE_ROW) return sqlite_error(db_, "count");
  return static_cast<std::size_t>(sqlite3_column_int64(st.stmt, 0));
}

ReportUploaderStats ReportUploader::stats() const {
  return {enqueued_.load(), delivered_.load(), rejected_.load(), send_failures_.load()};
}

Result<std::size_t> ReportUploader::send_one_batch(bool& more) {
  more = false;
  std::vector<std::pair<std::string, std::string>> rows;  // uid, body
  {
    std::lock_guard<std::mutex> lock(db_mutex_);
    Statement st;
    if (sqlite3_prepare_v2(db_, "SELECT report_uid, body FROM outbox ORDER BY seq LIMIT ?", -1, &st.stmt, nullptr) !=
        SQLITE_OK) {
      return sqlite_error(db_, "prepare select");
    }
    sqlite3_bind_int64(st.stmt, 1, static_cast<sqlite3_int64>(settings_.batch_size));
    int rc = 0;
    while ((rc = sqlite3_step(st.stmt)) == SQLITE_ROW) {
      rows.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(st.stmt, 0)),
                        reinterpret_cast<const char*>(sqlite3_column_text(st.stmt, 1)));
    }
    if (rc != SQLITE_DONE) return sqlite_error(db_, "select");
  }
  if (rows.empty()) return std::size_t{0};

  std::string payload = "{\"reports\":[";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (i > 0) payload.push_back(',');
    payload += rows[i].second;
  }
  payload += "]}";
  auto response = transport_->post("/api/v1/maps/" + settings_.map_name + "/reports", payload, "application/json");
  if (!response.ok()) {
    send_failures_.fetch_add(1);
    return response.status();
  }

  std::unordered_set<std::string> acknowledged;
  std::string reject_reason;
  if (response->status == 200) {
    FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, parse_json(response->body));
    if (!j.contains("results") || !j["results"].is_array()) return DataLoss("report answer without 'results'");
    for (const auto& r : j["results"]) {
      if (r.contains("report_uid") && r["report_uid"].is_string()) acknowledged.insert(r["report_uid"].get<std::string>());
    }
  } else if (response->status == 400 && rows.size() == 1) {
    // One report the server will never take: park it so the queue moves on.
    reject_reason = response->body;
  } else if (response->status == 400) {
    // Find the culprit by sending one at a time next round.
    send_failures_.fetch_add(1);
    return status_from_response(*response, "upload reports");
  } else {
    send_failures_.fetch_add(1);
    return status_from_response(*response, "upload reports");
  }

  std::lock_guard<std::mutex> lock(db_mutex_);
  FLEETMAP_RETURN_IF_ERROR(exec(db_, "BEGIN IMMEDIATE"));
  std::size_t removed = 0;
  for (const auto& [uid, body] : rows) {
    const bool acked = acknowledged.count(uid) > 0;
    if (!acked && reject_reason.empty()) continue;
    if (!reject_reason.empty()) {
      Statement park;
      sqlite3_prepare_v2(db_, "INSERT OR REPLACE INTO rejected VALUES (?, ?, ?, ?)", -1, &park.stmt, nullptr);
      sqlite3_bind_text(park.stmt, 1, uid.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(park.stmt, 2, body.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(park.stmt, 3, reject_reason.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_int64(park.stmt, 4, now_unix_ms());
      if (sqlite3_step(park.stmt) != SQLITE_DONE) {
        (void)exec(db_, "ROLLBACK");
        return sqlite_error(db_, "park rejected report");
      }
    }
    Statement del;
    sqlite3_prepare_v2(db_, "DELETE FROM outbox WHERE report_uid = ?", -1, &del.stmt, nullptr);
    sqlite3_bind_text(del.stmt, 1, uid.c_str(), -1, SQLITE_TRANSIENT);
    if (sqlite3_step(del.stmt) != SQLITE_DONE) {
      (void)exec(db_, "ROLLBACK");
      return sqlite_error(db_, "delete delivered report");
    }
    ++removed;
  }
  FLEETMAP_RETURN_IF_ERROR(exec(db_, "COMMIT"));
  if (reject_reason.empty()) {
    delivered_.fetch_add(removed);
  } else {
    rejected_.fetch_add(removed);
  }
  more = rows.size() == settings_.batch_size;
  return reject_reason.empty() ? removed : std::size_t{0};
}

Result<std::size_t> ReportUploader::flush() {
  std::lock_guard<std::mutex> lock(flush_mutex_);
  std::size_t total = 0;
  for (;;) {
    bool more = false;
    FLEETMAP_ASSIGN_OR_RETURN(const std::size_t sent, send_one_batch(more));
    total += sent;
    if (!more) return total;
  }
}

void ReportUploader::start() {
  std::lock_guard<std::mutex> lock(loop_mutex_);
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void ReportUploader::stop() {
  {
    std::lock_guard<std::mutex> lock(loop_mutex_);
    stopping_ = true;
  }
  loop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ReportUploader::loop() {
  double delay_s = settings_.flush_interval_s;
  bool backing_off = false;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(loop_mutex_);
      // While backing off, new reports wait for the delay: they are safe on disk.
      loop_cv_.wait_for(lock, std::chrono::duration<double>(delay_s),
                        [&] { return stopping_ || (wake_ && !backing_off); });
      if (stopping_) return;
      wake_ = false;
    }
    auto sent = flush();
    backing_off = !sent.ok();
    if (sent.ok()) {
      delay_s = settings_.flush_interval_s;
    } else {
      // Server away or refusing: back off, doubling up to the cap.
      delay_s = std::min(settings_.backoff_max_s, std::max(settings_.backoff_initial_s, delay_s * 2.0));
    }
  }
}

}  // namespace fleetmap::api
