// SqliteTileStore: the shared TileStore conformance suite
// (tests/storage/tile_store_conformance.cpp) on a fresh database file per
// test, plus what only the SQLite backend has: schema migrations of old
// files, refusing foreign or newer files, and store URIs. Crash safety is in
// crash_test.cpp.
#include "storage/sqlite_tile_store.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "storage/internal/sqlite_db.hpp"
#include "storage/internal/sqlite_schema.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"
#include "tests/storage/store_test_util.hpp"
#include "tests/storage/tile_store_conformance.hpp"

namespace fleetmap {
namespace {

using testing::BackendParam;
using testing::RawDb;
using testing::TempDir;

// Each test case gets its own directory and database file; every handle
// opens that file, as separate processes would.
class SqliteBackend final : public testing::TileStoreBackend {
 public:
  std::string prepare() override {
    dir_ = std::make_unique<TempDir>();
    path_ = dir_->file("map.db");
    return "";
  }
  std::unique_ptr<TileStore> open(int lock_timeout_ms) override {
    SqliteStoreOptions options;
    options.path = path_;
    options.busy_timeout_ms = lock_timeout_ms;
    auto store = SqliteTileStore::open(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::unique_ptr<TileStore>(std::move(store).value()) : nullptr;
  }
  void cleanup() override { dir_.reset(); }

  void exec(const std::string& sql) override { RawDb(path_).exec(sql); }
  std::int64_t int_value(const std::string& sql) override { return RawDb(path_).int_value(sql); }
  std::string first_column_rows(const std::string& sql) override {
    // text_rows joins columns with '|': the suite's queries select one column.
    return RawDb(path_).text_rows(sql);
  }
  std::string stored_blob() override { return RawDb(path_).blob_value("SELECT bytes FROM tile_blobs"); }
  void set_stored_blob(const std::string& bytes) override {
    RawDb(path_).set_blob("UPDATE tile_blobs SET bytes = ?1", bytes);
  }
  std::string key_range_plan() override {
    // The store's narrow-range form (storage/internal/key_range_query.hpp):
    // one seek per column, iy bounded in the key, not filtered.
    return RawDb(path_).text_rows(
        "EXPLAIN QUERY PLAN WITH RECURSIVE cols(ix) AS (SELECT -1 UNION ALL SELECT ix + 1 FROM cols WHERE ix < 1) "
        "SELECT h.version FROM cols CROSS JOIN tile_heads h WHERE h.map_id = 1 AND h.ix = cols.ix "
        "AND h.iy BETWEEN 2 AND 4 ORDER BY h.ix, h.iy");
  }
  std::vector<std::string> key_range_plan_markers() override {
    return {"SEARCH h USING PRIMARY KEY (map_id=? AND ix=? AND iy>? AND iy<?)"};
  }

 private:
  std::unique_ptr<TempDir> dir_;
  std::string path_;
};

}  // namespace

using testing::TileStoreConformanceTest;
INSTANTIATE_TEST_SUITE_P(Sqlite, TileStoreConformanceTest,
                         ::testing::Values(BackendParam{"sqlite", [] { return std::make_unique<SqliteBackend>(); }}),
                         testing::backend_param_name);

namespace {

// --- schema and opening ---

TEST(SqliteTileStoreSchema, OpeningAVersion1DatabaseMigratesIt) {
  TempDir dir;
  const std::string path = dir.file("v1.db");
  {
    RawDb raw(path);
    raw.exec("CREATE TABLE schema_version (version INTEGER NOT NULL); INSERT INTO schema_version VALUES (1);");
    raw.exec(sqlite::tile_store_migrations().at(0).sql);
    raw.exec(
        "INSERT INTO maps (id, name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, tile_size_m, "
        "quantization_m, created_unix_ms) VALUES (1, 'old', 'enu', 1, 2, 3, 20, 0.001, 42);"
        "INSERT INTO map_revisions VALUES (1, 0);");
    EXPECT_EQ(raw.int_value("SELECT count(*) FROM sqlite_master WHERE name = 'api_tokens'"), 0);
  }
  SqliteStoreOptions options;
  options.path = path;
  auto store = SqliteTileStore::open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->schema_version().value(), sqlite::latest_schema_version());
  EXPECT_GE(sqlite::latest_schema_version(), 2);
  // Tables of later versions work, and version-1 data is usable.
  EXPECT_NE(testing::expect_usable_after_migration_from_version_1(**store), 0);
  store->reset();
  EXPECT_EQ(RawDb(path).int_value("SELECT version FROM schema_version"), sqlite::latest_schema_version());
}

TEST(SqliteTileStoreSchema, RefusesNewerForeignAndNonSqliteFiles) {
  TempDir dir;
  SqliteStoreOptions options;
  options.path = dir.file("newer.db");
  RawDb(options.path)
      .exec("CREATE TABLE schema_version (version INTEGER NOT NULL); INSERT INTO schema_version VALUES (99);");
  auto newer = SqliteTileStore::open(options);
  ASSERT_FALSE(newer.ok());
  EXPECT_EQ(newer.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(newer.status().message().find("newer"), std::string::npos) << newer.status();

  options.path = dir.file("foreign.db");
  RawDb(options.path).exec("CREATE TABLE customers (id INTEGER);");
  auto foreign = SqliteTileStore::open(options);
  ASSERT_FALSE(foreign.ok());
  EXPECT_NE(foreign.status().message().find("not a fleetmap tile store"), std::string::npos) << foreign.status();

  options.path = dir.file("text.db");
  { std::ofstream(options.path) << "this is a text file, not a database, and it is long enough to have a header"; }
  auto text = SqliteTileStore::open(options);
  ASSERT_FALSE(text.ok());
  EXPECT_EQ(text.status().code(), StatusCode::kDataLoss) << text.status();

  options.path = dir.file("missing-dir/x.db");
  EXPECT_FALSE(SqliteTileStore::open(options).ok());
  options.path = ":memory:";
  EXPECT_EQ(SqliteTileStore::open(options).status().code(), StatusCode::kInvalidArgument);
}

TEST(OpenStore, AcceptsPathsAndSqliteUrisAndRoutesPostgres) {
  TempDir dir;
  for (const std::string& uri : {dir.file("a.db"), "sqlite:" + dir.file("b.db"), "sqlite://" + dir.file("c.db")}) {
    auto store = open_store(uri);
    ASSERT_TRUE(store.ok()) << uri << ": " << store.status();
    MapInfo info;
    info.name = "m";
    EXPECT_TRUE((*store)->create_map(info).ok());
  }
  EXPECT_TRUE(std::filesystem::exists(dir.file("b.db")));
  EXPECT_TRUE(std::filesystem::exists(dir.file("c.db")));
  // postgresql:// goes to the PostgreSQL store (tests/storage/postgres_tile_store_test.cpp);
  // with no server on the port it is kUnavailable, naming PostgreSQL.
  auto pg = open_store("postgresql://fleet@127.0.0.1:1/fleetmap?connect_timeout=2");
  ASSERT_FALSE(pg.ok());
  EXPECT_EQ(pg.status().code(), StatusCode::kUnavailable) << pg.status();
  EXPECT_NE(pg.status().message().find("PostgreSQL"), std::string::npos);
  EXPECT_EQ(open_store("http://example.com/x").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(open_store("").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(open_store("sqlite:").status().code(), StatusCode::kInvalidArgument);
}

// Issue 17: a full disk is the server's condition (503, retry later), not a
// request too large (413); a value too big for SQLite is the request's.
TEST(SqliteStatus, AFullDiskIsUnavailableNotResourceExhausted) {
  EXPECT_EQ(sqlite::status_from_sqlite(SQLITE_FULL, "insert blob", nullptr).code(), StatusCode::kUnavailable);
  EXPECT_NE(sqlite::status_from_sqlite(SQLITE_FULL, "insert blob", nullptr).message().find("disk is full"),
            std::string::npos);
  EXPECT_EQ(sqlite::status_from_sqlite(SQLITE_TOOBIG, "insert blob", nullptr).code(), StatusCode::kResourceExhausted);
}

TEST(TileStoreEnums, RoundTripThroughText) {
  for (VersionSource s : {VersionSource::kSurvey, VersionSource::kRepair, VersionSource::kManual}) {
    EXPECT_EQ(parse_version_source(to_string(s)), s);
  }
  for (VersionState s : {VersionState::kProposed, VersionState::kPublished, VersionState::kRejected}) {
    EXPECT_EQ(parse_version_state(to_string(s)), s);
  }
  for (Role r : {Role::kReader, Role::kRobot, Role::kOperator, Role::kAdmin}) EXPECT_EQ(parse_role(to_string(r)), r);
  EXPECT_EQ(parse_role("root"), std::nullopt);
  EXPECT_EQ(parse_version_state("Published"), std::nullopt);
  EXPECT_STREQ(to_string(VersionSource::kRepair), "repair");
}

}  // namespace
}  // namespace fleetmap
