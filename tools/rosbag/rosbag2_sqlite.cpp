// rosbag2's SQLite storage (rosbag2_storage_default_plugins, "sqlite3"):
// read in timestamp order with bound, read-only statements; written with the
// same schema for tests.
#include <sqlite3.h>

#include <map>
#include <memory>

#include "tools/rosbag/bag_source.hpp"
#include "tools/rosbag/ros_messages.hpp"
#include "tools/rosbag/rosbag2_sqlite_writer.hpp"

namespace fleetmap::rosbag {

namespace {

// Refuse a single message larger than this (the MCAP reader's record limit).
constexpr std::int64_t kMaxMessageBytes = std::int64_t{512} << 20;

std::string sqlite_error(sqlite3* db, const std::string& path, const char* what) {
  return path + ": " + what + ": " + (db != nullptr ? sqlite3_errmsg(db) : "out of memory");
}

struct Statement {
  sqlite3_stmt* s = nullptr;
  ~Statement() { sqlite3_finalize(s); }
};

std::string column_text(sqlite3_stmt* s, int i) {
  const unsigned char* t = sqlite3_column_text(s, i);
  return t != nullptr ? reinterpret_cast<const char*>(t) : "";
}

}  // namespace

Status read_rosbag2_sqlite(const std::string& path, const BagCallbacks& callbacks) {
  sqlite3* raw = nullptr;
  if (sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    const Status s = NotFound(sqlite_error(raw, path, "cannot open"));
    sqlite3_close(raw);
    return s;
  }
  std::unique_ptr<sqlite3, decltype(&sqlite3_close)> db(raw, &sqlite3_close);
  Statement topics;
  if (sqlite3_prepare_v2(db.get(), "SELECT id, name, type, serialization_format FROM topics", -1, &topics.s, nullptr) !=
      SQLITE_OK) {
    return InvalidArgument(sqlite_error(db.get(), path, "not a rosbag2 SQLite file (no topics table)"));
  }
  std::map<std::int64_t, BagTopic> by_id;
  int rc;
  while ((rc = sqlite3_step(topics.s)) == SQLITE_ROW) {
    BagTopic t;
    t.name = column_text(topics.s, 1);
    t.type = normalize_type_name(column_text(topics.s, 2));
    t.encoding = column_text(topics.s, 3);
    auto [it, inserted] = by_id.emplace(sqlite3_column_int64(topics.s, 0), std::move(t));
    if (inserted && callbacks.on_topic) FLEETMAP_RETURN_IF_ERROR(callbacks.on_topic(it->second));
  }
  if (rc != SQLITE_DONE) return DataLoss(sqlite_error(db.get(), path, "reading topics"));
  Statement messages;
  if (sqlite3_prepare_v2(db.get(), "SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id", -1,
                         &messages.s, nullptr) != SQLITE_OK) {
    return InvalidArgument(sqlite_error(db.get(), path, "not a rosbag2 SQLite file (no messages table)"));
  }
  BagMessage m;
  m.file = path;
  while ((rc = sqlite3_step(messages.s)) == SQLITE_ROW) {
    const std::int64_t row = sqlite3_column_int64(messages.s, 0);
    const auto topic = by_id.find(sqlite3_column_int64(messages.s, 1));
    if (topic == by_id.end()) {
      return InvalidArgument(path + ": message row " + std::to_string(row) + " names an unknown topic id");
    }
    const std::int64_t stamp = sqlite3_column_int64(messages.s, 2);
    if (stamp < 0) return InvalidArgument(path + ": message row " + std::to_string(row) + " has a negative timestamp");
    const int bytes = sqlite3_column_bytes(messages.s, 3);
    if (bytes > kMaxMessageBytes) {
      return ResourceExhausted(path + ": message row " + std::to_string(row) + " is larger than the limit");
    }
    const void* blob = sqlite3_column_blob(messages.s, 3);
    m.topic = &topic->second;
    m.log_time_ns = static_cast<std::uint64_t>(stamp);
    m.data = std::string_view(static_cast<const char*>(blob), blob != nullptr ? static_cast<std::size_t>(bytes) : 0);
    m.offset = static_cast<std::uint64_t>(row);
    if (callbacks.on_message) {
      FLEETMAP_RETURN_IF_ERROR(
          callbacks.on_message(m).with_context(path + " row " + std::to_string(row) + " " + topic->second.name));
    }
  }
  if (rc != SQLITE_DONE) return DataLoss(sqlite_error(db.get(), path, "reading messages"));
  return Status::Ok();
}

Result<Rosbag2SqliteWriter> Rosbag2SqliteWriter::open(const std::string& path) {
  Rosbag2SqliteWriter w;
  w.path_ = path;
  if (sqlite3_open_v2(path.c_str(), &w.db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) != SQLITE_OK) {
    return InvalidArgument(sqlite_error(w.db_, path, "cannot create"));
  }
  const char* schema =
      "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
      "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
      "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, "
      "data BLOB NOT NULL);"
      "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
      "BEGIN;";
  if (sqlite3_exec(w.db_, schema, nullptr, nullptr, nullptr) != SQLITE_OK) {
    return InvalidArgument(sqlite_error(w.db_, path, "cannot create the rosbag2 tables"));
  }
  if (sqlite3_prepare_v2(w.db_, "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)", -1, &w.insert_,
                         nullptr) != SQLITE_OK) {
    return Internal(sqlite_error(w.db_, path, "prepare"));
  }
  return w;
}

Rosbag2SqliteWriter::Rosbag2SqliteWriter(Rosbag2SqliteWriter&& o) noexcept
    : db_(o.db_), insert_(o.insert_), next_topic_(o.next_topic_), path_(std::move(o.path_)) {
  o.db_ = nullptr;
  o.insert_ = nullptr;
}

Rosbag2SqliteWriter::~Rosbag2SqliteWriter() {
  sqlite3_finalize(insert_);
  sqlite3_close(db_);
}

Result<std::int64_t> Rosbag2SqliteWriter::add_topic(const std::string& name, const std::string& type) {
  Statement s;
  if (sqlite3_prepare_v2(db_,
                         "INSERT INTO topics(id, name, type, serialization_format, offered_qos_profiles) "
                         "VALUES (?1, ?2, ?3, 'cdr', '')",
                         -1, &s.s, nullptr) != SQLITE_OK) {
    return Internal(sqlite_error(db_, path_, "prepare"));
  }
  const std::int64_t id = next_topic_++;
  sqlite3_bind_int64(s.s, 1, id);
  sqlite3_bind_text(s.s, 2, name.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.s, 3, type.c_str(), -1, SQLITE_TRANSIENT);
  if (sqlite3_step(s.s) != SQLITE_DONE) return Unavailable(sqlite_error(db_, path_, "insert topic"));
  return id;
}

Status Rosbag2SqliteWriter::write(std::int64_t topic_id, std::int64_t stamp_ns, std::string_view cdr) {
  sqlite3_reset(insert_);
  sqlite3_bind_int64(insert_, 1, topic_id);
  sqlite3_bind_int64(insert_, 2, stamp_ns);
  sqlite3_bind_blob(insert_, 3, cdr.data(), static_cast<int>(cdr.size()), SQLITE_TRANSIENT);
  if (sqlite3_step(insert_) != SQLITE_DONE) return Unavailable(sqlite_error(db_, path_, "insert message"));
  return Status::Ok();
}

Status Rosbag2SqliteWriter::close() {
  if (sqlite3_exec(db_, "COMMIT;", nullptr, nullptr, nullptr) != SQLITE_OK) {
    return Unavailable(sqlite_error(db_, path_, "commit"));
  }
  return Status::Ok();
}

}  // namespace fleetmap::rosbag
