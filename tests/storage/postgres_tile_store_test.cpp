// PostgresTileStore against a real PostgreSQL server: the semantic cases of
// sqlite_tile_store_test.cpp, plus what only a shared server has (two store
// handles — two servers — committing to the same tile).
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
#include <limits>
#include <thread>
#include <vector>

#include "storage/internal/pg_schema.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"
#include "tests/storage/store_test_util.hpp"

namespace fleetmap {
namespace {

using testing::make_blob;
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

 private:
  PGconn* conn_ = nullptr;
};

std::string fresh_schema_name() {
  static std::atomic<int> counter{0};
  return "fleetmap_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
}

// A store in a fresh schema; drops it afterwards.
class PostgresTileStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(PgServer::instance->error().empty()) << PgServer::instance->error();
    schema_ = fresh_schema_name();
    store_ = open_handle();
    ASSERT_NE(store_, nullptr);
    MapInfo info;
    info.name = "campus";
    info.origin = {48.1, 11.5, 520.0};
    auto map = store_->create_map(info);
    ASSERT_TRUE(map.ok()) << map.status();
    map_ = map->id;
  }
  void TearDown() override {
    store_.reset();
    if (!schema_.empty() && PgServer::instance->error().empty()) {
      RawPg(uri(), "").exec("DROP SCHEMA IF EXISTS \"" + schema_ + "\" CASCADE");
    }
  }
  static const std::string& uri() { return PgServer::instance->uri(); }
  // Another handle on the same schema: what a second server would have.
  std::unique_ptr<PostgresTileStore> open_handle(int lock_timeout_ms = 5000) {
    PostgresStoreOptions options;
    options.uri = uri();
    options.schema = schema_;
    options.lock_timeout_ms = lock_timeout_ms;
    auto store = PostgresTileStore::open(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::move(store).value() : nullptr;
  }
  std::int64_t count(const std::string& table) { return RawPg(uri(), schema_).int_value("SELECT count(*) FROM " + table); }

  std::string schema_;
  std::unique_ptr<PostgresTileStore> store_;
  MapId map_ = 0;
};

TEST_F(PostgresTileStoreTest, MapsAreCreatedOnceAndValidated) {
  auto info = store_->map_info("campus");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->id, map_);
  EXPECT_DOUBLE_EQ(info->origin.lat_deg, 48.1);
  EXPECT_DOUBLE_EQ(info->origin.alt_m, 520.0);
  EXPECT_DOUBLE_EQ(info->tile_size_m, 20.0);
  EXPECT_DOUBLE_EQ(info->quantization_m, 0.001);
  EXPECT_GT(info->created_unix_ms, 0);
  EXPECT_EQ(store_->current_revision(map_).value(), 0);

  MapInfo again;
  again.name = "campus";
  EXPECT_EQ(store_->create_map(again).status().code(), StatusCode::kAlreadyExists);
  MapInfo bad;
  bad.name = "has space";
  EXPECT_EQ(store_->create_map(bad).status().code(), StatusCode::kInvalidArgument);
  bad.name = "Other";  // sorts before "campus" in byte order
  ASSERT_TRUE(store_->create_map(bad).ok());
  auto maps = store_->list_maps();
  ASSERT_TRUE(maps.ok());
  ASSERT_EQ(maps->size(), 2u);
  EXPECT_EQ((*maps)[0].name, "Other");
  EXPECT_EQ((*maps)[1].name, "campus");

  EXPECT_EQ(store_->map_info("nope").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->current_revision(999).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->head(999, {0, 0}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->commit(999, make_commit({0, 0}, std::nullopt, 1)).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->schema_version().value(), pg::latest_schema_version());
}

TEST_F(PostgresTileStoreTest, FirstCommitPublishesAndReadsBackByteExact) {
  const CommitRequest req = make_commit({3, -4}, std::nullopt, 1, 5000);
  auto v1 = store_->commit(map_, req);
  ASSERT_TRUE(v1.ok()) << v1.status();
  EXPECT_EQ(v1->version, 1);
  EXPECT_EQ(v1->parent_version, std::nullopt);
  EXPECT_EQ(v1->state, VersionState::kPublished);
  EXPECT_EQ(v1->revision, 1);
  EXPECT_EQ(v1->content_hash, sha256_hex(req.blob));
  EXPECT_EQ(store_->current_revision(map_).value(), 1);

  auto head = store_->read_head(map_, {3, -4});
  ASSERT_TRUE(head.ok()) << head.status();
  EXPECT_EQ(head->bytes, req.blob);  // binary bytea: every byte, NULs included
  EXPECT_EQ(head->info.version, 1);
  EXPECT_EQ(head->info.author, "tester");
  EXPECT_EQ(head->info.point_count, 5000u);
  EXPECT_EQ(decode_tile(head->bytes)->points.size(), 5000u);

  EXPECT_EQ(store_->head(map_, {3, 4}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->read_version(map_, {3, -4}, 2).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->read_version(map_, {3, -4}, 1)->bytes, req.blob);

  // Another handle (a restart, or another server) sees it.
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  EXPECT_EQ(other->head(map_, {3, -4})->content_hash, v1->content_hash);
}

TEST_F(PostgresTileStoreTest, ConflictingCommitsAreRefusedAndWriteNothing) {
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, 1, 2)).ok());
  const auto versions = count("tile_versions");
  const auto blobs = count("tile_blobs");
  for (std::optional<std::int64_t> stale : {std::optional<std::int64_t>(), std::optional<std::int64_t>(1),
                                            std::optional<std::int64_t>(7)}) {
    auto r = store_->commit(map_, make_commit({0, 0}, stale, 3));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kAborted);
    EXPECT_NE(r.status().message().find("head is version 2"), std::string::npos) << r.status();
  }
  EXPECT_EQ(store_->commit(map_, make_commit({0, 0}, 1, 3, 50, VersionState::kProposed)).status().code(),
            StatusCode::kAborted);
  EXPECT_EQ(count("tile_versions"), versions);
  EXPECT_EQ(count("tile_blobs"), blobs);
  EXPECT_EQ(store_->current_revision(map_).value(), 2);
  EXPECT_EQ(store_->head(map_, {0, 0})->version, 2);
}

TEST_F(PostgresTileStoreTest, InvalidCommitsAreRefusedWithTheSharedChecks) {
  CommitRequest wrong_key = make_commit({1, 1}, std::nullopt, 1);
  wrong_key.key = {1, 2};
  CommitRequest garbage = make_commit({1, 1}, std::nullopt, 1);
  garbage.blob = "definitely not a tile";
  CommitRequest no_author = make_commit({1, 1}, std::nullopt, 1);
  no_author.author.clear();
  TileCloud cloud;
  cloud.key = {1, 1};
  cloud.points = {{1, 2, 3, 0}};
  TileCodecOptions coarse;
  coarse.quantization_m = 0.01;
  CommitRequest quantized = make_commit({1, 1}, std::nullopt, 1);
  quantized.blob = encode_tile(cloud, coarse).value();
  quantized.point_count = 1;
  for (const CommitRequest& r : {wrong_key, garbage, no_author, quantized}) {
    EXPECT_EQ(store_->commit(map_, r).status().code(), StatusCode::kInvalidArgument) << store_->commit(map_, r).status();
  }
  EXPECT_NE(store_->commit(map_, quantized).status().message().find("quantized"), std::string::npos);
  EXPECT_EQ(count("tile_versions"), 0);
  EXPECT_EQ(count("tile_blobs"), 0);
  EXPECT_EQ(store_->current_revision(map_).value(), 0);
}

TEST_F(PostgresTileStoreTest, ProposalsArePublishedOrRejected) {
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, std::nullopt, 1)).ok());
  auto proposal = store_->commit(map_, make_commit({5, 5}, 1, 2, 60, VersionState::kProposed));
  ASSERT_TRUE(proposal.ok()) << proposal.status();
  EXPECT_EQ(proposal->version, 2);
  EXPECT_EQ(proposal->revision, std::nullopt);
  EXPECT_EQ(store_->head(map_, {5, 5})->version, 1);
  EXPECT_EQ(store_->current_revision(map_).value(), 1);
  ASSERT_EQ(store_->list_proposed(map_)->size(), 1u);

  auto published = store_->publish_version(map_, {5, 5}, 2, "reviewer");
  ASSERT_TRUE(published.ok()) << published.status();
  EXPECT_EQ(published->revision, 2);
  EXPECT_EQ(store_->read_head(map_, {5, 5})->info.point_count, 60u);
  EXPECT_TRUE(store_->list_proposed(map_)->empty());
  EXPECT_EQ(store_->publish_version(map_, {5, 5}, 2, "reviewer").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->publish_version(map_, {5, 5}, 9, "reviewer").status().code(), StatusCode::kNotFound);

  // A proposal whose parent is no longer the head cannot be published.
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, 2, 3, 50, VersionState::kProposed)).ok());  // v3
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, 2, 4)).ok());                               // v4 over v2
  auto stale = store_->publish_version(map_, {5, 5}, 3, "reviewer");
  EXPECT_EQ(stale.status().code(), StatusCode::kAborted);
  EXPECT_NE(stale.status().message().find("head is version 4"), std::string::npos) << stale.status();
  EXPECT_EQ(store_->version_info(map_, {5, 5}, 3)->state, VersionState::kProposed);
  auto rejected = store_->reject_version(map_, {5, 5}, 3, "reviewer", "stale");
  ASSERT_TRUE(rejected.ok()) << rejected.status();
  EXPECT_EQ(store_->version_info(map_, {5, 5}, 3)->state, VersionState::kRejected);
  EXPECT_EQ(store_->reject_version(map_, {5, 5}, 4, "reviewer", "no").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->current_revision(map_).value(), 3);
}

TEST_F(PostgresTileStoreTest, RollbackRestoresOldContentWithoutCopyingBytes) {
  const CommitRequest first = make_commit({2, 2}, std::nullopt, 1);
  auto v1 = store_->commit(map_, first);
  ASSERT_TRUE(v1.ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({2, 2}, 1, 2)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({2, 2}, 2, 3, 50, VersionState::kProposed)).ok());
  const auto blobs = count("tile_blobs");

  EXPECT_EQ(store_->rollback(map_, {2, 2}, 1, 1, "operator", "undo").status().code(), StatusCode::kAborted);
  EXPECT_EQ(store_->rollback(map_, {2, 2}, 3, 2, "operator", "undo").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->rollback(map_, {2, 2}, 2, 2, "operator", "undo").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->rollback(map_, {2, 2}, 8, 2, "operator", "undo").status().code(), StatusCode::kNotFound);

  auto v4 = store_->rollback(map_, {2, 2}, 1, 2, "operator", "bad repair");
  ASSERT_TRUE(v4.ok()) << v4.status();
  EXPECT_EQ(v4->version, 4);
  EXPECT_EQ(v4->parent_version, 2);
  EXPECT_EQ(v4->rollback_of, 1);
  EXPECT_EQ(v4->source, VersionSource::kManual);
  EXPECT_EQ(v4->revision, 3);
  EXPECT_EQ(v4->content_hash, v1->content_hash);
  EXPECT_EQ(store_->read_head(map_, {2, 2})->bytes, first.blob);
  EXPECT_EQ(count("tile_blobs"), blobs);
  auto history = store_->history(map_, {2, 2});
  ASSERT_EQ(history->size(), 4u);
  EXPECT_EQ((*history)[3].rollback_of, 1);
  EXPECT_TRUE(store_->history(map_, {9, 9})->empty());
}

TEST_F(PostgresTileStoreTest, ChangesSinceListsPublicationsInRevisionOrder) {
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());                    // r1
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 1}, std::nullopt, 2)).ok());                    // r2
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, 1, 3, 50, VersionState::kProposed)).ok());  // -
  ASSERT_TRUE(store_->commit(map_, make_commit({1, 0}, std::nullopt, 4)).ok());                    // r3
  ASSERT_TRUE(store_->publish_version(map_, {0, 0}, 2, "reviewer").ok());                          // r4
  auto all = store_->changes_since(map_, 0, 100);
  ASSERT_TRUE(all.ok()) << all.status();
  const std::vector<std::pair<TileKey, std::int64_t>> want = {{{0, 0}, 1}, {{0, 1}, 1}, {{1, 0}, 1}, {{0, 0}, 2}};
  ASSERT_EQ(all->size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ((*all)[i].revision, static_cast<std::int64_t>(i + 1));
    EXPECT_EQ((*all)[i].key, want[i].first);
    EXPECT_EQ((*all)[i].version, want[i].second);
  }
  EXPECT_EQ(store_->changes_since(map_, 2, 100)->size(), 2u);
  EXPECT_EQ(store_->changes_since(map_, 0, 1)->size(), 1u);
  EXPECT_TRUE(store_->changes_since(map_, 4, 100)->empty());
  EXPECT_TRUE(store_->changes_since(map_, 0, 0)->empty());
  EXPECT_EQ(store_->changes_since(map_, 0, std::numeric_limits<std::size_t>::max())->size(), 4u);
}

TEST_F(PostgresTileStoreTest, ListHeadsByKeyRangeUsesThePrimaryKey) {
  {
    auto batch = store_->begin_batch(map_);
    ASSERT_TRUE(batch.ok()) << batch.status();
    for (int ix = -5; ix < 5; ++ix)
      for (int iy = -5; iy < 5; ++iy) ASSERT_TRUE((*batch)->commit(make_commit({ix, iy}, std::nullopt, 7, 5)).ok());
    ASSERT_TRUE((*batch)->finish().ok());
  }
  auto box = store_->list_heads(map_, TileKeyRange{{-1, 2}, {1, 4}});
  ASSERT_TRUE(box.ok()) << box.status();
  std::vector<TileKey> keys;
  for (const auto& v : *box) keys.push_back(v.key);
  const std::vector<TileKey> want = {{-1, 2}, {-1, 3}, {-1, 4}, {0, 2}, {0, 3}, {0, 4}, {1, 2}, {1, 3}, {1, 4}};
  EXPECT_EQ(keys, want);
  EXPECT_EQ(store_->list_heads(map_, std::nullopt)->size(), 100u);
  EXPECT_TRUE(store_->list_heads(map_, TileKeyRange{{10, 10}, {20, 20}})->empty());
  EXPECT_EQ(store_->list_heads(map_, TileKeyRange{{1, 0}, {0, 0}}).status().code(), StatusCode::kInvalidArgument);

  // The box is an index condition on tile_heads' primary key (the table is
  // tiny, so sequential scans are disabled to show the index can serve it).
  RawPg raw(uri(), schema_);
  raw.exec("SET enable_seqscan = off");
  const std::string plan = raw.text("EXPLAIN SELECT version FROM tile_heads WHERE map_id = 1 AND ix BETWEEN -1 AND 1 "
                                    "AND iy BETWEEN 2 AND 4 ORDER BY ix, iy");
  EXPECT_NE(plan.find("tile_heads_pkey"), std::string::npos) << plan;
  EXPECT_NE(plan.find("Index Cond"), std::string::npos) << plan;
}

TEST_F(PostgresTileStoreTest, ValidityLivesBesideTheGeometry) {
  auto v1 = store_->commit(map_, make_commit({0, 0}, std::nullopt, 1));
  ASSERT_TRUE(v1.ok());
  EXPECT_EQ(store_->validity(map_, {0, 0}).status().code(), StatusCode::kNotFound);
  TileValidity validity{{0, 0}, 0.4, true, R"({"reports":3})", 0};
  ASSERT_TRUE(store_->put_validity(map_, validity).ok());
  auto got = store_->validity(map_, {0, 0});
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_DOUBLE_EQ(got->score, 0.4);
  EXPECT_TRUE(got->flagged);
  EXPECT_EQ(got->evidence_json, R"({"reports":3})");
  EXPECT_GT(got->updated_unix_ms, 0);
  validity.score = 0.9;
  validity.flagged = false;
  ASSERT_TRUE(store_->put_validity(map_, validity).ok());  // upsert
  EXPECT_DOUBLE_EQ(store_->validity(map_, {0, 0})->score, 0.9);
  ASSERT_TRUE(store_->put_validity(map_, {{3, 3}, 0.1, true, "", 5}).ok());
  EXPECT_EQ(store_->list_validity(map_, false)->size(), 2u);
  auto flagged = store_->list_validity(map_, true);
  ASSERT_EQ(flagged->size(), 1u);
  EXPECT_EQ((*flagged)[0].key, (TileKey{3, 3}));
  EXPECT_EQ((*flagged)[0].updated_unix_ms, 5);
  EXPECT_EQ(store_->head(map_, {0, 0})->content_hash, v1->content_hash);
  EXPECT_EQ(store_->current_revision(map_).value(), 1);
  EXPECT_EQ(count("tile_versions"), 1);
  EXPECT_EQ(store_->put_validity(map_, {{0, 0}, 1.5, false, "", 0}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->put_validity(999, validity).code(), StatusCode::kNotFound);
}

MismatchReport report(const std::string& uid, TileKey key) {
  MismatchReport r;
  r.report_uid = uid;
  r.key = key;
  r.robot_id = "robot-1";
  r.observed_unix_ms = 1000;
  r.tile_version = 1;
  r.points_in_tile = 500;
  r.inlier_ratio = 0.3;
  r.unexplained_ratio = 0.5;
  r.free_space_violation_ratio = 0.1;
  r.pose_disagreement_m = 0.8;
  r.pose_std_m = 0.05;
  r.author = "robot-1";
  r.detail_json = "{}";
  return r;
}

TEST_F(PostgresTileStoreTest, ReportsAreIdempotentByUid) {
  auto first = store_->add_report(map_, report("u1", {0, 0}));
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_GT(first->id, 0);
  MismatchReport retry = report("u1", {0, 0});
  retry.inlier_ratio = 0.9;
  auto second = store_->add_report(map_, retry);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->id, first->id);
  EXPECT_DOUBLE_EQ(second->inlier_ratio, 0.3);
  EXPECT_EQ(count("mismatch_reports"), 1);

  MapInfo other;
  other.name = "other";
  const MapId other_map = store_->create_map(other)->id;
  ASSERT_TRUE(store_->add_report(other_map, report("u1", {0, 0})).ok());  // uids are per map
  ASSERT_TRUE(store_->add_report(map_, report("u2", {1, 0})).ok());
  ASSERT_TRUE(store_->add_report(map_, report("u3", {0, 0})).ok());
  auto all = store_->list_reports(map_, 0, std::nullopt, 100);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 3u);
  EXPECT_EQ((*all)[0].report_uid, "u1");
  EXPECT_EQ((*all)[2].report_uid, "u3");
  EXPECT_EQ(store_->list_reports(map_, 0, TileKey{0, 0}, 100)->size(), 2u);
  auto after = store_->list_reports(map_, (*all)[0].id, std::nullopt, 1);
  ASSERT_EQ(after->size(), 1u);
  EXPECT_EQ((*after)[0].report_uid, "u2");
  EXPECT_DOUBLE_EQ((*after)[0].pose_disagreement_m, 0.8);
  EXPECT_EQ((*after)[0].points_in_tile, 500u);

  MismatchReport bad = report("u9", {0, 0});
  bad.inlier_ratio = 1.2;
  EXPECT_EQ(store_->add_report(map_, bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->add_report(999, report("u5", {0, 0})).status().code(), StatusCode::kNotFound);
}

TEST_F(PostgresTileStoreTest, ConcurrentRetriesOfOneReportStoreItOnce) {
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  std::vector<std::int64_t> ids(8, 0);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      auto r = (t % 2 == 0 ? store_.get() : other.get())->add_report(map_, report("same", {0, 0}));
      if (r.ok()) ids[static_cast<std::size_t>(t)] = r->id; else ++failures;
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  for (std::int64_t id : ids) EXPECT_EQ(id, ids[0]);
  EXPECT_EQ(count("mismatch_reports"), 1);
}

TEST_F(PostgresTileStoreTest, TokensAreStoredHashedAndFoundUntilRevoked) {
  ApiToken token;
  token.name = "robot-1";
  token.role = Role::kRobot;
  token.secret_sha256_hex = sha256_hex("secret-1");
  auto added = store_->add_token(token);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_GT(added->id, 0);
  EXPECT_EQ(store_->add_token(token).status().code(), StatusCode::kAlreadyExists);
  ApiToken same_secret = token;
  same_secret.name = "robot-2";
  EXPECT_EQ(store_->add_token(same_secret).status().code(), StatusCode::kAlreadyExists);
  ApiToken bad = token;
  bad.name = "x";
  bad.secret_sha256_hex = "secret-in-clear";
  EXPECT_EQ(store_->add_token(bad).status().code(), StatusCode::kInvalidArgument);
  // Only the hash is in the database.
  EXPECT_EQ(RawPg(uri(), schema_).text("SELECT secret_sha256_hex FROM api_tokens"), sha256_hex("secret-1") + "\n");

  auto found = store_->find_token(sha256_hex("secret-1"));
  ASSERT_TRUE(found.ok()) << found.status();
  EXPECT_EQ(found->name, "robot-1");
  EXPECT_EQ(found->role, Role::kRobot);
  EXPECT_EQ(store_->find_token(sha256_hex("other")).status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(store_->revoke_token("robot-1").ok());
  EXPECT_EQ(store_->find_token(sha256_hex("secret-1")).status().code(), StatusCode::kNotFound);
  auto tokens = store_->list_tokens();
  ASSERT_EQ(tokens->size(), 1u);
  ASSERT_TRUE((*tokens)[0].revoked_unix_ms.has_value());
  const auto revoked_at = *(*tokens)[0].revoked_unix_ms;
  ASSERT_TRUE(store_->revoke_token("robot-1").ok());
  EXPECT_EQ(*(*store_->list_tokens())[0].revoked_unix_ms, revoked_at);
  EXPECT_EQ(store_->revoke_token("nobody").code(), StatusCode::kNotFound);
}

TEST_F(PostgresTileStoreTest, BatchLandsTogetherOrNotAtAll) {
  {
    auto batch = store_->begin_batch(map_);
    ASSERT_TRUE(batch.ok()) << batch.status();
    for (int i = 0; i < 10; ++i) ASSERT_TRUE((*batch)->commit(make_commit({i, 0}, std::nullopt, 1)).ok());
    EXPECT_EQ(store_->head(map_, {0, 0}).status().code(), StatusCode::kNotFound);  // not visible yet
  }  // destroyed without finish(): rolled back
  EXPECT_EQ(count("tile_versions"), 0);
  EXPECT_EQ(count("tile_blobs"), 0);
  EXPECT_EQ(store_->current_revision(map_).value(), 0);

  auto batch = store_->begin_batch(map_);
  ASSERT_TRUE(batch.ok());
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, 1, 2)).ok());  // sees its own writes
  EXPECT_EQ((*batch)->commit(make_commit({0, 0}, 1, 3)).status().code(), StatusCode::kAborted);  // undoes itself only
  EXPECT_TRUE((*batch)->commit(make_commit({1, 0}, std::nullopt, 4, 10)).ok());
  ASSERT_TRUE((*batch)->finish().ok());
  EXPECT_EQ((*batch)->commit(make_commit({2, 0}, std::nullopt, 1)).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ((*batch)->finish().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->head(map_, {0, 0})->version, 2);
  EXPECT_EQ(store_->current_revision(map_).value(), 3);
  EXPECT_EQ(count("tile_versions"), 3);
  EXPECT_EQ(store_->begin_batch(999).status().code(), StatusCode::kNotFound);
}

TEST_F(PostgresTileStoreTest, ConcurrentCommitsToDifferentTilesAllLandWithGapFreeRevisions) {
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  constexpr int kThreads = 4;
  constexpr int kPerThread = 10;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      TileStore* s = t % 2 == 0 ? static_cast<TileStore*>(store_.get()) : other.get();
      for (int i = 0; i < kPerThread; ++i) {
        if (!s->commit(map_, make_commit({t, i}, std::nullopt, static_cast<unsigned>(t * 100 + i), 20)).ok()) ++failures;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(store_->current_revision(map_).value(), kThreads * kPerThread);
  auto changes = store_->changes_since(map_, 0, 1000);
  ASSERT_EQ(changes->size(), static_cast<std::size_t>(kThreads * kPerThread));
  for (std::size_t i = 0; i < changes->size(); ++i) EXPECT_EQ((*changes)[i].revision, static_cast<std::int64_t>(i + 1));
}

TEST_F(PostgresTileStoreTest, TwoServersCommittingToTheSameTileGetExactlyOneWinner) {
  // Two store handles with their own connection pools stand for two servers.
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());
  constexpr int kThreads = 6;
  for (std::int64_t base = 1; base <= 3; ++base) {
    std::atomic<int> wins{0}, conflicts{0}, other_errors{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        TileStore* s = t % 2 == 0 ? static_cast<TileStore*>(store_.get()) : other.get();
        auto r = s->commit(map_, make_commit({0, 0}, base, static_cast<unsigned>(base * 10 + t), 20));
        if (r.ok()) {
          ++wins;
        } else if (r.status().code() == StatusCode::kAborted) {
          ++conflicts;
        } else {
          ++other_errors;
          ADD_FAILURE() << r.status();
        }
      });
    }
    for (auto& th : threads) th.join();
    EXPECT_EQ(wins.load(), 1) << "base " << base;
    EXPECT_EQ(conflicts.load(), kThreads - 1) << "base " << base;
    EXPECT_EQ(other_errors.load(), 0);
    EXPECT_EQ(store_->head(map_, {0, 0})->version, base + 1);
    EXPECT_EQ(other->head(map_, {0, 0})->version, base + 1);
  }
  EXPECT_EQ(store_->history(map_, {0, 0})->size(), 4u);
  EXPECT_EQ(store_->current_revision(map_).value(), 4);
}

TEST_F(PostgresTileStoreTest, AnOpenBatchMakesOtherServersWaitThenGiveUpNeverHang) {
  auto second = open_handle(/*lock_timeout_ms=*/200);
  ASSERT_NE(second, nullptr);
  auto batch = store_->begin_batch(map_);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  const auto t0 = std::chrono::steady_clock::now();
  auto blocked = second->commit(map_, make_commit({1, 1}, std::nullopt, 2));
  const auto waited = std::chrono::steady_clock::now() - t0;
  ASSERT_FALSE(blocked.ok());
  EXPECT_EQ(blocked.status().code(), StatusCode::kUnavailable) << blocked.status();
  EXPECT_GE(waited, std::chrono::milliseconds(150));
  EXPECT_LT(waited, std::chrono::seconds(5));
  EXPECT_EQ(second->head(map_, {0, 0}).status().code(), StatusCode::kNotFound);  // reads are not blocked
  // Other maps are not blocked either.
  MapInfo elsewhere;
  elsewhere.name = "elsewhere";
  auto m2 = second->create_map(elsewhere);
  ASSERT_TRUE(m2.ok()) << m2.status();
  EXPECT_TRUE(second->commit(m2->id, make_commit({0, 0}, std::nullopt, 3)).ok());
  ASSERT_TRUE((*batch)->finish().ok());

  EXPECT_EQ(second->head(map_, {0, 0})->version, 1);
  ASSERT_TRUE(second->commit(map_, make_commit({0, 0}, 1, 3)).ok());
  EXPECT_EQ(store_->commit(map_, make_commit({0, 0}, 1, 4)).status().code(), StatusCode::kAborted);
  EXPECT_EQ(store_->head(map_, {0, 0})->version, 2);
}

TEST_F(PostgresTileStoreTest, CorruptBlobInTheDatabaseIsDataLoss) {
  const CommitRequest req = make_commit({4, 4}, std::nullopt, 1, 200);
  ASSERT_TRUE(store_->commit(map_, req).ok());
  RawPg raw(uri(), schema_);
  std::string bytes = req.blob;
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x10);
  raw.set_bytes("UPDATE tile_blobs SET bytes = $1", bytes);
  auto head = store_->read_head(map_, {4, 4});
  ASSERT_FALSE(head.ok());
  EXPECT_EQ(head.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(head.status().message().find("checksum"), std::string::npos) << head.status();
  EXPECT_EQ(store_->read_version(map_, {4, 4}, 1).status().code(), StatusCode::kDataLoss);
  raw.set_bytes("UPDATE tile_blobs SET bytes = $1", req.blob.substr(0, req.blob.size() - 3));
  EXPECT_EQ(store_->read_head(map_, {4, 4}).status().code(), StatusCode::kDataLoss);
  raw.set_bytes("UPDATE tile_blobs SET bytes = $1", make_blob({4, 5}, 200, 1));
  raw.exec("UPDATE tile_versions SET blob_bytes = (SELECT length(bytes) FROM tile_blobs)");
  auto swapped = store_->read_head(map_, {4, 4});
  EXPECT_EQ(swapped.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(swapped.status().message().find("another tile"), std::string::npos) << swapped.status();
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
    raw.exec("INSERT INTO maps (name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, tile_size_m, "
             "quantization_m, created_unix_ms) VALUES ('old', 'enu', 1, 2, 3, 20, 0.001, 42)");
    raw.exec("INSERT INTO map_revisions SELECT id, 0 FROM maps");
    EXPECT_EQ(raw.text("SELECT to_regclass('api_tokens')"), "\n");  // NULL: not there yet
  }
  auto store = open();
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->schema_version().value(), pg::latest_schema_version());
  auto old = (*store)->map_info("old");
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ(old->created_unix_ms, 42);
  ApiToken token;
  token.name = "t";
  token.secret_sha256_hex = sha256_hex("s");
  EXPECT_TRUE((*store)->add_token(token).ok());
  EXPECT_TRUE((*store)->commit(old->id, make_commit({0, 0}, std::nullopt, 1)).ok());
  // Opening again (a second server starting) migrates nothing and works.
  auto again = open();
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ((*again)->head(old->id, {0, 0})->version, 1);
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
}  // namespace fleetmap

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  fleetmap::PgServer::instance = new fleetmap::PgServer;
  ::testing::AddGlobalTestEnvironment(fleetmap::PgServer::instance);  // gtest owns it
  return RUN_ALL_TESTS();
}
