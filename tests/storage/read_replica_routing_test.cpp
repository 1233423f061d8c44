// Read-your-writes with a read replica (api/read_router.hpp) on a real
// PostgreSQL server: the primary and the "replica" are two stores (schemas),
// the replica a copy made by migrate_store that lags until copied again, as a
// hot standby lags its primary. A client that committed revision R and says
// so is never served an older state; without the header reads go to the
// replica; a replica that fails sends reads to the primary.
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "api/http_transport.hpp"
#include "storage/postgres_tile_store.hpp"
#include "storage/store_migration.hpp"
#include "storage/store_transfer.hpp"
#include "tests/api/api_test_support.hpp"
#include "tests/storage/pg_test_env.hpp"

namespace fleetmap {
namespace {

using api::testing::make_blob;
using api::testing::RunningServer;
using nlohmann::json;

class ReadReplicaTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(testing::pg_test_error().empty()) << testing::pg_test_error();
    primary_schema_ = testing::fresh_pg_schema();
    replica_schema_ = testing::fresh_pg_schema();
    primary_ = open(primary_schema_);
    ASSERT_NE(primary_, nullptr);
    MapInfo info;
    info.name = "demo";
    info.origin = {31.0251, 121.4335, 10.0};
    auto map = primary_->create_map(info);
    ASSERT_TRUE(map.ok()) << map.status();
    map_ = *map;
    for (int ix = 0; ix < 2; ++ix) {
      CommitRequest c;
      c.key = {ix, 0};
      c.blob = make_blob(c.key, 100, 1);
      c.point_count = 100;
      c.author = "survey";
      ASSERT_TRUE(primary_->commit(map_.id, c).ok());
    }
    auto secret = api::generate_token_secret();
    ASSERT_TRUE(secret.ok());
    op_secret_ = *secret;
    ApiToken token;
    token.name = "alice";
    token.role = Role::kOperator;
    token.secret_sha256_hex = api::hash_token_secret(op_secret_);
    ASSERT_TRUE(primary_->add_token(token).ok());
    copy_to_replica();
    replica_ = open(replica_schema_);
    ASSERT_NE(replica_, nullptr);
  }
  void TearDown() override {
    primary_.reset();
    replica_.reset();
    testing::drop_pg_schema(primary_schema_);
    testing::drop_pg_schema(replica_schema_);
  }

  static std::shared_ptr<TileStore> open(const std::string& schema) {
    PostgresStoreOptions options;
    options.uri = testing::pg_test_uri();
    options.schema = schema;
    auto store = PostgresTileStore::open(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::shared_ptr<TileStore>(std::move(store).value()) : nullptr;
  }
  // The replica replays the primary up to now.
  void copy_to_replica() {
    PostgresStoreOptions from, to;
    from.uri = to.uri = testing::pg_test_uri();
    from.schema = primary_schema_;
    to.schema = replica_schema_;
    auto source = open_postgres_transfer(from);
    auto dest = open_postgres_transfer(to);
    ASSERT_TRUE(source.ok() && dest.ok());
    MigrationOptions options;
    options.job = "replay-" + std::to_string(++copies_);
    options.verify_blobs = false;
    auto copied = migrate_store(**source, **dest, options);
    ASSERT_TRUE(copied.ok()) << copied.status();
  }

  std::unique_ptr<api::HttpTransport> transport(const RunningServer& server, bool read_your_writes) {
    api::HttpTransportSettings s;
    s.server_url = server.url();
    s.token = op_secret_;
    s.max_attempts = 1;
    s.read_your_writes = read_your_writes;
    auto t = api::HttpTransport::create(s);
    EXPECT_TRUE(t.ok()) << t.status();
    return t.ok() ? std::move(t).value() : nullptr;
  }

  static std::string commit_path(TileKey key, std::int64_t based_on) {
    return "/api/v1/maps/demo/tiles/" + std::to_string(key.ix) + "/" + std::to_string(key.iy) +
           "/versions?based_on_version=" + std::to_string(based_on);
  }

  std::string primary_schema_, replica_schema_, op_secret_;
  std::shared_ptr<TileStore> primary_, replica_;
  MapInfo map_;
  int copies_ = 0;
};

TEST_F(ReadReplicaTest, AClientThatCommittedRevisionRIsNeverServedAnOlderState) {
  RunningServer server(primary_, api::ApiServerSettings{}, replica_);
  auto op = server.client(op_secret_);
  const std::int64_t r0 = primary_->current_revision(map_.id).value();

  // No header: the replica answers.
  auto res = op.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Read-From"), "replica");
  EXPECT_EQ(json::parse(res->body)["current_revision"], r0);

  // A commit answers with its revision; reads that state it go to the primary.
  res = op.Post(commit_path({0, 0}, 1), make_blob({0, 0}, 100, 2), "application/octet-stream");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  const std::string r1 = res->get_header_value("X-Fleetmap-Revision");
  ASSERT_EQ(r1, std::to_string(r0 + 1));
  const httplib::Headers seen = {{"X-Fleetmap-Min-Revision", r1}};
  res = op.Get("/api/v1/maps/demo/tiles/0/0", seen);
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Read-From"), "primary");
  EXPECT_EQ(json::parse(res->body)["version"], 2);
  res = op.Get("/api/v1/maps/demo/changes?since=" + std::to_string(r0), seen);
  ASSERT_TRUE(res);
  EXPECT_EQ(json::parse(res->body)["changes"].size(), 1u) << res->body;
  // Without it the lagging replica answers: the policy promises nothing more.
  res = op.Get("/api/v1/maps/demo/tiles/0/0");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Read-From"), "replica");
  EXPECT_EQ(json::parse(res->body)["version"], 1);

  // Once the replica has replayed R it serves that client again.
  copy_to_replica();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // past the cached replica revision
  res = op.Get("/api/v1/maps/demo/tiles/0/0", seen);
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Read-From"), "replica");
  EXPECT_EQ(json::parse(res->body)["version"], 2);

  // A malformed header is the client's error.
  res = op.Get("/api/v1/maps/demo", {{"X-Fleetmap-Min-Revision", "soon"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
}

TEST_F(ReadReplicaTest, TheRepoClientReadsItsOwnCommitsWhileTheReplicaLags) {
  RunningServer server(primary_, api::ApiServerSettings{}, replica_);
  auto client = transport(server, /*read_your_writes=*/true);
  auto plain = transport(server, /*read_your_writes=*/false);
  ASSERT_TRUE(client && plain);
  bool plain_saw_stale = false;
  for (int i = 0; i < 8; ++i) {
    const std::int64_t based_on = 1 + i;
    auto committed =
        client->post(commit_path({1, 0}, based_on), make_blob({1, 0}, 100, 10 + i), "application/octet-stream");
    ASSERT_TRUE(committed.ok()) << committed.status();
    ASSERT_EQ(committed->status, 201) << committed->body;
    for (const std::string& path :
         {std::string("/api/v1/maps/demo/tiles/1/0"), std::string("/api/v1/maps/demo/tiles/1/0/history")}) {
      auto read = client->get(path);
      ASSERT_TRUE(read.ok()) << read.status();
      ASSERT_EQ(read->status, 200) << read->body;
      const json j = json::parse(read->body);
      const std::int64_t version = j.contains("versions") ? j["versions"].back()["version"].get<std::int64_t>()
                                                          : j["version"].get<std::int64_t>();
      EXPECT_GE(version, based_on + 1) << path << " served from " << read->header("X-Fleetmap-Read-From");
    }
    auto stale = plain->get("/api/v1/maps/demo/tiles/1/0");
    ASSERT_TRUE(stale.ok());
    plain_saw_stale = plain_saw_stale || json::parse(stale->body)["version"].get<std::int64_t>() < based_on + 1;
    if (i % 3 == 2) copy_to_replica();  // the standby catches up now and then
  }
  EXPECT_TRUE(plain_saw_stale) << "the replica never lagged: the test would show nothing";
  EXPECT_GE(client->seen_revision(), primary_->current_revision(map_.id).value());
}

TEST_F(ReadReplicaTest, AFailedReplicaSendsReadsToThePrimary) {
  RunningServer server(primary_, api::ApiServerSettings{}, replica_);
  auto op = server.client(op_secret_);
  auto res = op.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Read-From"), "replica");
  testing::drop_pg_schema(replica_schema_);  // the standby is gone
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  res = op.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Read-From"), "primary");
}

}  // namespace
}  // namespace fleetmap
