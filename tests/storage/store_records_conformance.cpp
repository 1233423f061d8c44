// The TileStore contract for what is stored beside the tiles, once for every
// backend: validity, mismatch reports (idempotent by uid) and API tokens.
#include <string>
#include <thread>
#include <vector>

#include "storage/sha256.hpp"
#include "tests/storage/store_test_util.hpp"
#include "tests/storage/tile_store_conformance.hpp"

namespace fleetmap::testing {
namespace {

TEST_P(TileStoreConformanceTest, ValidityLivesBesideTheGeometry) {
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
  EXPECT_GT(got->updated_unix_ms, 0);  // 0 asks the store to stamp it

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

  // The geometry did not change: same head, hash, revision.
  EXPECT_EQ(store_->head(map_, {0, 0})->content_hash, v1->content_hash);
  EXPECT_EQ(store_->current_revision(map_).value(), 1);
  EXPECT_EQ(count("tile_versions"), 1);

  for (double bad : {-0.1, 1.5, std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_EQ(store_->put_validity(map_, {{0, 0}, bad, false, "", 0}).code(), StatusCode::kInvalidArgument) << bad;
  }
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
  r.detail_json = R"({"stamp_s": 12.5})";
  return r;
}

TEST_P(TileStoreConformanceTest, ReportsAreIdempotentByUid) {
  auto first = store_->add_report(map_, report("u1", {0, 0}));
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_GT(first->id, 0);
  EXPECT_GT(first->received_unix_ms, 0);
  MismatchReport retry = report("u1", {0, 0});
  retry.inlier_ratio = 0.9;  // a retried upload returns what was stored first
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
  const MismatchReport& u2 = (*after)[0];
  EXPECT_EQ(u2.report_uid, "u2");
  EXPECT_EQ(u2.key, (TileKey{1, 0}));
  EXPECT_EQ(u2.robot_id, "robot-1");
  EXPECT_EQ(u2.observed_unix_ms, 1000);
  EXPECT_EQ(u2.tile_version, 1);
  EXPECT_EQ(u2.points_in_tile, 500u);
  EXPECT_DOUBLE_EQ(u2.unexplained_ratio, 0.5);
  EXPECT_DOUBLE_EQ(u2.free_space_violation_ratio, 0.1);
  EXPECT_DOUBLE_EQ(u2.pose_disagreement_m, 0.8);
  EXPECT_DOUBLE_EQ(u2.pose_std_m, 0.05);
  EXPECT_EQ(u2.detail_json, R"({"stamp_s": 12.5})");

  MismatchReport bad = report("u9", {0, 0});
  bad.inlier_ratio = 1.2;
  EXPECT_EQ(store_->add_report(map_, bad).status().code(), StatusCode::kInvalidArgument);
  bad = report("", {0, 0});
  EXPECT_EQ(store_->add_report(map_, bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->add_report(999, report("u5", {0, 0})).status().code(), StatusCode::kNotFound);
}

TEST_P(TileStoreConformanceTest, ConcurrentRetriesOfOneReportStoreItOnce) {
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  std::vector<std::int64_t> ids(8, 0);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      auto r = (t % 2 == 0 ? store_.get() : other.get())->add_report(map_, report("same", {0, 0}));
      if (r.ok()) {
        ids[static_cast<std::size_t>(t)] = r->id;
      } else {
        ++failures;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  for (std::int64_t id : ids) EXPECT_EQ(id, ids[0]);
  EXPECT_EQ(count("mismatch_reports"), 1);
}

TEST_P(TileStoreConformanceTest, TokensAreStoredHashedAndFoundUntilRevoked) {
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
  EXPECT_EQ(backend_->first_column_rows("SELECT secret_sha256_hex FROM api_tokens"), sha256_hex("secret-1") + "\n");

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
  ASSERT_TRUE(store_->revoke_token("robot-1").ok());  // idempotent, keeps the first time
  EXPECT_EQ(*(*store_->list_tokens())[0].revoked_unix_ms, revoked_at);
  EXPECT_EQ(store_->revoke_token("nobody").code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace fleetmap::testing
