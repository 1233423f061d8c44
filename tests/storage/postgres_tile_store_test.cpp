// PostgresTileStore against a real PostgreSQL server: the shared TileStore
// conformance suite (tests/storage/tile_store_conformance.cpp), where every
// extra handle stands for another server with its own connection pool, plus
// what only PostgreSQL has: schema migrations, row locks that leave other
// maps writable during a batch, and postgresql:// URIs.
//
// The server: FLEETMAP_TEST_PG_URI if set, else one started for this binary
// by tools/pg_test_server.sh (and stopped at exit). If neither works every
// test fails with the reason; nothing is skipped silently. Each test gets its
// own schema, dropped afterwards, so tests are independent.
#include "storage/postgres_tile_store.hpp"

#include <gtest/gtest.h>
#include <libpq-fe.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "storage/internal/pg_schema.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"
#include "tests/storage/pg_test_env.hpp"
#include "tests/storage/store_test_util.hpp"
#include "tests/storage/tile_store_conformance.hpp"

namespace fleetmap {
namespace {

using testing::BackendParam;
using testing::make_commit;

// --- the server ---

class PgServer : public ::testing::Environment {
 public:
  static PgServer* instance;

  void SetUp() override {
    if (const char* uri = std::getenv("FLEETMAP_TEST_PG_URI"); uri != nullptr && *uri != '\0') {
      uri_ = uri;
      return;
    }
    const std::string command = std::string(FLEETMAP_PG_TEST_SERVER) + " start 2>&1";
    FILE* out = ::popen(command.c_str(), "r");
    if (out == nullptr) {
      error_ = "cannot run " + command;
      return;
    }
    std::string text;
    char buffer[512];
    while (std::fgets(buffer, sizeof buffer, out) != nullptr) text += buffer;
    const int rc = ::pclose(out);
    for (std::size_t pos = 0; pos < text.size();) {
      const std::size_t end = std::min(text.find('\n', pos), text.size());
      const std::string line = text.substr(pos, end - pos);
      if (line.rfind("FLEETMAP_PG_DIR=", 0) == 0) dir_ = line.substr(16);
      if (line.rfind("FLEETMAP_TEST_PG_URI='", 0) == 0) uri_ = line.substr(22, line.size() - 23);
      pos = end + 1;
    }
    if (rc != 0 || uri_.empty()) {
      error_ = "could not start PostgreSQL with " + std::string(FLEETMAP_PG_TEST_SERVER) +
               " (install the postgresql package: tools/setup.sh, or set FLEETMAP_TEST_PG_URI):\n" + text;
      uri_.clear();
    }
  }
  void TearDown() override {
    if (dir_.empty()) return;
    const std::string command = std::string(FLEETMAP_PG_TEST_SERVER) + " stop '" + dir_ + "'";
    EXPECT_EQ(std::system(command.c_str()), 0) << command;
  }

  const std::string& uri() const { return uri_; }
  const std::string& error() const { return error_; }

 private:
  std::string uri_;
  std::string dir_;
  std::string error_;
};
PgServer* PgServer::instance = nullptr;

// Direct SQL on the test schema, bypassing the store.
class RawPg {
 public:
  RawPg(const std::string& uri, const std::string& schema) {
    const char* keys[] = {"dbname", nullptr};
    const char* values[] = {uri.c_str(), nullptr};
    conn_ = PQconnectdbParams(keys, values, 1);
    EXPECT_EQ(PQstatus(conn_), CONNECTION_OK) << PQerrorMessage(conn_);
    exec("SET client_min_messages = warning");  // no NOTICEs from DROP ... CASCADE
    if (!schema.empty()) exec("SET search_path TO \"" + schema + "\"");
  }
  ~RawPg() { PQfinish(conn_); }
  RawPg(const RawPg&) = delete;
  RawPg& operator=(const RawPg&) = delete;

  void exec(const std::string& sql) {
    PGresult* r = PQexec(conn_, sql.c_str());
    EXPECT_TRUE(PQresultStatus(r) == PGRES_COMMAND_OK || PQresultStatus(r) == PGRES_TUPLES_OK)
        << sql << ": " << PQerrorMessage(conn_);
    PQclear(r);
  }
  std::string text(const std::string& sql) {  // every row's first column, one per line
    PGresult* r = PQexec(conn_, sql.c_str());
    EXPECT_EQ(PQresultStatus(r), PGRES_TUPLES_OK) << sql << ": " << PQerrorMessage(conn_);
    std::string out;
    for (int i = 0; i < PQntuples(r); ++i) out += std::string(PQgetvalue(r, i, 0)) + "\n";
    PQclear(r);
    return out;
  }
  std::int64_t int_value(const std::string& sql) {
    const std::string t = text(sql);
    return t.empty() ? -1 : std::stoll(t);
  }
  // Runs an UPDATE with one binary bytea parameter $1.
  void set_bytes(const std::string& sql, const std::string& bytes) {
    const char* values[] = {bytes.data()};
    const int lengths[] = {static_cast<int>(bytes.size())};
    const int formats[] = {1};
    const Oid types[] = {17};
    PGresult* r = PQexecParams(conn_, sql.c_str(), 1, types, values, lengths, formats, 0);
    EXPECT_EQ(PQresultStatus(r), PGRES_COMMAND_OK) << PQerrorMessage(conn_);
    PQclear(r);
  }
  // The first column of the first row, fetched in binary (bytea as raw bytes).
  std::string bytes(const std::string& sql) {
    PGresult* r = PQexecParams(conn_, sql.c_str(), 0, nullptr, nullptr, nullptr, nullptr, /*resultFormat=*/1);
    EXPECT_EQ(PQresultStatus(r), PGRES_TUPLES_OK) << sql << ": " << PQerrorMessage(conn_);
    std::string out;
    if (PQresultStatus(r) == PGRES_TUPLES_OK && PQntuples(r) > 0) {
      out.assign(PQgetvalue(r, 0, 0), static_cast<std::size_t>(PQgetlength(r, 0, 0)));
    }
    PQclear(r);
    return out;
  }

 private:
  PGconn* conn_ = nullptr;
};

std::string fresh_schema_name() {
  static std::atomic<int> counter{0};
  return "fleetmap_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
}

// Each test case gets its own schema on the shared server; every handle is a
// PostgresTileStore with its own pool on that schema, as another server would be.
class PostgresBackend final : public testing::TileStoreBackend {
 public:
  std::string prepare() override {
    if (!PgServer::instance->error().empty()) return PgServer::instance->error();
    schema_ = fresh_schema_name();
    return "";
  }
  std::unique_ptr<TileStore> open(int lock_timeout_ms) override {
    PostgresStoreOptions options;
    options.uri = PgServer::instance->uri();
    options.schema = schema_;
    options.lock_timeout_ms = lock_timeout_ms;
    auto store = PostgresTileStore::open(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::unique_ptr<TileStore>(std::move(store).value()) : nullptr;
  }
  void cleanup() override {
    if (!schema_.empty() && PgServer::instance->error().empty()) {
      RawPg(PgServer::instance->uri(), "").exec("DROP SCHEMA IF EXISTS \"" + schema_ + "\" CASCADE");
    }
  }

  void exec(const std::string& sql) override { raw().exec(sql); }
  std::int64_t int_value(const std::string& sql) override { return raw().int_value(sql); }
  std::string first_column_rows(const std::string& sql) override { return raw().text(sql); }
  std::string stored_blob() override { return raw().bytes("SELECT bytes FROM tile_blobs"); }
  void set_stored_blob(const std::string& bytes) override {
    raw().set_bytes("UPDATE tile_blobs SET bytes = $1", bytes);
  }
  std::string key_range_plan() override {
    // The table is tiny, so sequential scans are disabled to show the index can serve it.
    RawPg r(PgServer::instance->uri(), schema_);
    r.exec("SET enable_seqscan = off");
    // The store's narrow-range form (storage/internal/key_range_query.hpp):
    // one index scan per column with iy in the index condition.
    return r.text(
        "EXPLAIN SELECT h.version FROM generate_series(-1, 1) AS cols(ix) CROSS JOIN LATERAL "
        "(SELECT h.ix, h.iy, h.version FROM tile_heads h WHERE h.map_id = 1 AND h.ix = cols.ix "
        "AND h.iy BETWEEN 2 AND 4 OFFSET 0) h ORDER BY h.ix, h.iy");
  }
  std::vector<std::string> key_range_plan_markers() override { return {"tile_heads_pkey", "ix = cols.ix", "iy >= 2"}; }

  const std::string& schema() const { return schema_; }

 private:
  RawPg raw() { return RawPg(PgServer::instance->uri(), schema_); }
  std::string schema_;
};

}  // namespace

using testing::TileStoreConformanceTest;
INSTANTIATE_TEST_SUITE_P(Postgres, TileStoreConformanceTest,
                         ::testing::Values(BackendParam{"postgres",
                                                        [] { return std::make_unique<PostgresBackend>(); }}),
                         testing::backend_param_name);

namespace {

// --- what only PostgreSQL has ---

// A store in a fresh schema, for the backend-specific cases below.
class PostgresTileStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string why = backend_.prepare();
    ASSERT_TRUE(why.empty()) << why;
    store_ = backend_.open(5000);
    ASSERT_NE(store_, nullptr);
    MapInfo info;
    info.name = "campus";
    auto map = store_->create_map(info);
    ASSERT_TRUE(map.ok()) << map.status();
    map_ = map->id;
  }
  void TearDown() override {
    store_.reset();
    backend_.cleanup();
  }
  std::unique_ptr<PostgresTileStore> open_pg_handle(int lock_timeout_ms) {
    PostgresStoreOptions options;
    options.uri = PgServer::instance->uri();
    options.schema = backend_.schema();
    options.lock_timeout_ms = lock_timeout_ms;
    auto store = PostgresTileStore::open(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::move(store).value() : nullptr;
  }

  PostgresBackend backend_;
  std::unique_ptr<TileStore> store_;
  MapId map_ = 0;
};

TEST_F(PostgresTileStoreTest, ANewSchemaIsAtTheLatestVersion) {
  auto handle = open_pg_handle(5000);
  ASSERT_NE(handle, nullptr);
  EXPECT_EQ(handle->schema_version().value(), pg::latest_schema_version());
}

TEST_F(PostgresTileStoreTest, AnOpenBatchLocksOneMapNotTheOthers) {
  // Unlike SQLite's database-wide write lock, PostgreSQL's row locks leave
  // other maps writable while a batch holds one map (the shared part of this
  // behaviour is TileStoreConformanceTest.AnOpenBatchMakesOtherWritersWait...).
  auto second = open_pg_handle(/*lock_timeout_ms=*/200);
  ASSERT_NE(second, nullptr);
  auto batch = store_->begin_batch(map_);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  EXPECT_EQ(second->commit(map_, make_commit({1, 1}, std::nullopt, 2)).status().code(), StatusCode::kUnavailable);
  MapInfo elsewhere;
  elsewhere.name = "elsewhere";
  auto m2 = second->create_map(elsewhere);
  ASSERT_TRUE(m2.ok()) << m2.status();
  EXPECT_TRUE(second->commit(m2->id, make_commit({0, 0}, std::nullopt, 3)).ok());
  ASSERT_TRUE((*batch)->finish().ok());
  EXPECT_EQ(second->head(map_, {0, 0})->version, 1);
}

// --- schema and opening ---

class PostgresSchemaTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(PgServer::instance->error().empty()) << PgServer::instance->error();
    schema_ = fresh_schema_name();
    RawPg(PgServer::instance->uri(), "").exec("CREATE SCHEMA \"" + schema_ + "\"");
  }
  void TearDown() override {
    if (PgServer::instance->error().empty()) {
      RawPg(PgServer::instance->uri(), "").exec("DROP SCHEMA IF EXISTS \"" + schema_ + "\" CASCADE");
    }
  }
  Result<std::unique_ptr<PostgresTileStore>> open() {
    PostgresStoreOptions options;
    options.uri = PgServer::instance->uri();
    options.schema = schema_;
    return PostgresTileStore::open(options);
  }
  std::string schema_;
};

TEST_F(PostgresSchemaTest, OpeningAVersion1SchemaMigratesIt) {
  {
    RawPg raw(PgServer::instance->uri(), schema_);
    raw.exec("CREATE TABLE schema_version (version INTEGER NOT NULL); INSERT INTO schema_version VALUES (1)");
    raw.exec(pg::tile_store_migrations().at(0).sql);
    raw.exec(
        "INSERT INTO maps (name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, tile_size_m, "
        "quantization_m, created_unix_ms) VALUES ('old', 'enu', 1, 2, 3, 20, 0.001, 42)");
    raw.exec("INSERT INTO map_revisions SELECT id, 0 FROM maps");
    EXPECT_EQ(raw.text("SELECT to_regclass('api_tokens')"), "\n");  // NULL: not there yet
  }
  auto store = open();
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->schema_version().value(), pg::latest_schema_version());
  const MapId old = testing::expect_usable_after_migration_from_version_1(**store);
  ASSERT_NE(old, 0);
  // Opening again (a second server starting) migrates nothing and works.
  auto again = open();
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ((*again)->head(old, {0, 0})->version, 1);
}

TEST_F(PostgresSchemaTest, RefusesNewerAndForeignSchemas) {
  RawPg raw(PgServer::instance->uri(), schema_);
  raw.exec("CREATE TABLE schema_version (version INTEGER NOT NULL); INSERT INTO schema_version VALUES (99)");
  auto newer = open();
  ASSERT_FALSE(newer.ok());
  EXPECT_EQ(newer.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(newer.status().message().find("newer"), std::string::npos) << newer.status();

  raw.exec("DROP TABLE schema_version; CREATE TABLE customers (id INTEGER)");
  auto foreign = open();
  ASSERT_FALSE(foreign.ok());
  EXPECT_EQ(foreign.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(foreign.status().message().find("not a fleetmap tile store"), std::string::npos) << foreign.status();
}

TEST(PostgresOpen, OpenStoreAcceptsPostgresUrisAndReportsUnreachableServers) {
  ASSERT_TRUE(PgServer::instance->error().empty()) << PgServer::instance->error();
  // The test URI through open_store, with the schema chosen in the URI itself.
  const std::string schema = fresh_schema_name();
  const std::string uri = PgServer::instance->uri() + "&options=-csearch_path%3D" + schema;
  RawPg(PgServer::instance->uri(), "").exec("CREATE SCHEMA \"" + schema + "\"");
  {
    auto store = open_store(uri);
    ASSERT_TRUE(store.ok()) << store.status();
    MapInfo info;
    info.name = "m";
    EXPECT_TRUE((*store)->create_map(info).ok());
    EXPECT_EQ((*store)->list_maps()->size(), 1u);
  }
  EXPECT_EQ(RawPg(PgServer::instance->uri(), schema).int_value("SELECT count(*) FROM maps"), 1);
  RawPg(PgServer::instance->uri(), "").exec("DROP SCHEMA \"" + schema + "\" CASCADE");

  auto unreachable = open_store("postgresql://fleet@127.0.0.1:1/fleetmap?connect_timeout=2");
  ASSERT_FALSE(unreachable.ok());
  EXPECT_EQ(unreachable.status().code(), StatusCode::kUnavailable) << unreachable.status();
  PostgresStoreOptions bad;
  EXPECT_EQ(PostgresTileStore::open(bad).status().code(), StatusCode::kInvalidArgument);
  bad.uri = PgServer::instance->uri();
  bad.max_connections = 0;
  EXPECT_EQ(PostgresTileStore::open(bad).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace

namespace testing {
const std::string& pg_test_uri() { return PgServer::instance->uri(); }
const std::string& pg_test_error() { return PgServer::instance->error(); }
std::string fresh_pg_schema() { return fresh_schema_name(); }
void drop_pg_schema(const std::string& schema) {
  RawPg(PgServer::instance->uri(), "").exec("DROP SCHEMA IF EXISTS \"" + schema + "\" CASCADE");
}
}  // namespace testing

}  // namespace fleetmap

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  fleetmap::PgServer::instance = new fleetmap::PgServer;
  ::testing::AddGlobalTestEnvironment(fleetmap::PgServer::instance);  // gtest owns it
  return RUN_ALL_TESTS();
}
