// migrate_store (storage/store_migration.hpp) between SQLite and a real
// PostgreSQL server: a round trip keeps every row (digests and counts, and
// the rows read back through TileStore), a copy stopped half way resumes to
// the same result without resending what committed, and a destination that
// holds other data or differs after the copy is refused.
#include "storage/store_migration.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <memory>
#include <string>

#include "storage/sqlite_tile_store.hpp"
#include "tests/storage/pg_test_env.hpp"
#include "tests/storage/store_test_util.hpp"

namespace fleetmap {
namespace {

using testing::make_commit;

struct SourceCounts {
  std::uint64_t versions = 0;
  std::uint64_t reports = 0;
};

// A store with everything a migration must keep: two maps, published,
// proposed, rejected and rolled-back versions, a shared blob, validity,
// reports interleaved between maps (ids are global), tokens (one revoked).
SourceCounts fill_source(TileStore& store) {
  SourceCounts counts;
  MapInfo a;
  a.name = "district";
  a.origin = {48.1, 11.5, 520.25};
  a.description = "the district";
  MapInfo b;
  b.name = "campus";
  b.tile_size_m = 20.0;
  const MapId ma = store.create_map(a).value().id;
  const MapId mb = store.create_map(b).value().id;
  for (int ix = -2; ix <= 2; ++ix) {
    for (int iy = 0; iy < 3; ++iy) {
      const TileKey key{ix, iy};
      EXPECT_TRUE(store.commit(ma, make_commit(key, std::nullopt, 10 * ix + iy + 100)).ok());
      ++counts.versions;
    }
  }
  const TileKey busy{0, 0};
  EXPECT_TRUE(store.commit(ma, make_commit(busy, 1, 7)).ok());  // v2
  auto proposed = make_commit(busy, 2, 8, 50, VersionState::kProposed);
  EXPECT_TRUE(store.commit(ma, proposed).ok());  // v3, proposed then published
  EXPECT_TRUE(store.publish_version(ma, busy, 3, "reviewer").ok());
  EXPECT_TRUE(store.commit(ma, make_commit(busy, 3, 9, 50, VersionState::kProposed)).ok());  // v4 rejected
  EXPECT_TRUE(store.reject_version(ma, busy, 4, "reviewer", "seam is off").ok());
  EXPECT_TRUE(store.rollback(ma, busy, 1, 3, "operator", "back to survey").ok());               // v5 = v1's blob
  EXPECT_TRUE(store.commit(ma, make_commit({1, 1}, 1, 11, 50, VersionState::kProposed)).ok());  // stays proposed
  counts.versions += 5;
  EXPECT_TRUE(store.commit(mb, make_commit({5, 5}, std::nullopt, 12)).ok());

  TileValidity v;
  v.key = busy;
  v.score = 0.375;
  v.flagged = true;
  v.evidence_json = R"({"reports":3})";
  v.updated_unix_ms = 1700000000123;
  EXPECT_TRUE(store.put_validity(ma, v).ok());
  v.key = {1, 2};
  v.score = 0.9;
  v.flagged = false;
  EXPECT_TRUE(store.put_validity(ma, v).ok());

  for (int i = 0; i < 7; ++i) {
    MismatchReport r;
    r.report_uid = "uid-" + std::to_string(i);
    r.key = {i % 3, 0};
    r.robot_id = "robot-" + std::to_string(i % 2);
    r.observed_unix_ms = 1700000000000 + i;
    r.tile_version = 1;
    r.points_in_tile = 100 + i;
    r.inlier_ratio = 0.5 + 0.01 * i;
    r.author = "robot";
    r.detail_json = "{}";
    EXPECT_TRUE(store.add_report(i % 2 == 0 ? ma : mb, r).ok());
    if (i % 2 == 0) ++counts.reports;
  }
  ApiToken t;
  t.name = "ops";
  t.role = Role::kOperator;
  t.secret_sha256_hex = std::string(64, 'a');
  EXPECT_TRUE(store.add_token(t).ok());
  t.name = "old";
  t.role = Role::kRobot;
  t.secret_sha256_hex = std::string(64, 'b');
  EXPECT_TRUE(store.add_token(t).ok());
  EXPECT_TRUE(store.revoke_token("old").ok());
  return counts;
}

std::unique_ptr<StoreTransfer> open_sqlite(const std::string& path) {
  auto t = open_sqlite_transfer(path);
  EXPECT_TRUE(t.ok()) << t.status();
  return t.ok() ? std::move(t).value() : nullptr;
}

class StoreMigrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(testing::pg_test_error().empty()) << testing::pg_test_error();
    schema_ = testing::fresh_pg_schema();
    source_ = open_sqlite(dir_.file("source.db"));
    ASSERT_NE(source_, nullptr);
    counts_ = fill_source(source_->store());
  }
  void TearDown() override {
    if (!schema_.empty() && testing::pg_test_error().empty()) testing::drop_pg_schema(schema_);
  }
  std::unique_ptr<StoreTransfer> open_pg() {
    PostgresStoreOptions options;
    options.uri = testing::pg_test_uri();
    options.schema = schema_;
    auto t = open_postgres_transfer(options);
    EXPECT_TRUE(t.ok()) << t.status();
    return t.ok() ? std::move(t).value() : nullptr;
  }
  static MigrationOptions options(std::size_t batch_rows = 3) {
    MigrationOptions o;
    o.job = "test";
    o.batch_rows = batch_rows;
    return o;
  }

  testing::TempDir dir_;
  std::string schema_;
  std::unique_ptr<StoreTransfer> source_;
  SourceCounts counts_;
};

TEST_F(StoreMigrationTest, SqliteToPostgresToSqliteKeepsEveryRow) {
  auto pg = open_pg();
  ASSERT_NE(pg, nullptr);
  auto there = migrate_store(*source_, *pg, options());
  ASSERT_TRUE(there.ok()) << there.status();
  auto back_end = open_sqlite(dir_.file("back.db"));
  auto back = migrate_store(*pg, *back_end, options(100));
  ASSERT_TRUE(back.ok()) << back.status();

  auto a = digest_store(*source_, true);
  auto p = digest_store(*pg, true);
  auto b = digest_store(*back_end, true);
  ASSERT_TRUE(a.ok() && p.ok() && b.ok());
  EXPECT_EQ(a->sha256, p->sha256);
  EXPECT_EQ(a->sha256, b->sha256);
  ASSERT_EQ(b->maps.size(), 2u);
  EXPECT_EQ(b->maps[0].name, "campus");
  EXPECT_EQ(b->maps[1].name, "district");
  EXPECT_EQ(b->maps[1].versions, counts_.versions);
  EXPECT_EQ(b->maps[1].heads, 15u);
  EXPECT_EQ(b->maps[1].validity, 2u);
  EXPECT_EQ(b->maps[1].reports, counts_.reports);
  EXPECT_EQ(b->maps[1].revision, a->maps[1].revision);
  EXPECT_EQ(b->tokens, 2u);

  // The rows read back through TileStore, not only their digest.
  TileStore& src = source_->store();
  TileStore& dst = back_end->store();
  const MapInfo ms = src.map_info("district").value();
  const MapInfo md = dst.map_info("district").value();
  EXPECT_EQ(md.id, ms.id);
  EXPECT_EQ(md.created_unix_ms, ms.created_unix_ms);
  const auto hs = src.history(ms.id, {0, 0}).value();
  const auto hd = dst.history(md.id, {0, 0}).value();
  ASSERT_EQ(hd.size(), 5u);
  for (std::size_t i = 0; i < hs.size(); ++i) {
    EXPECT_EQ(hd[i].content_hash, hs[i].content_hash);
    EXPECT_EQ(hd[i].state, hs[i].state);
    EXPECT_EQ(hd[i].revision, hs[i].revision);
    EXPECT_EQ(hd[i].created_unix_ms, hs[i].created_unix_ms);
    EXPECT_EQ(hd[i].rollback_of, hs[i].rollback_of);
  }
  EXPECT_EQ(dst.head(md.id, {0, 0}).value().version, 5);
  EXPECT_EQ(dst.read_head(md.id, {0, 0}).value().bytes, src.read_version(ms.id, {0, 0}, 1).value().bytes);
  EXPECT_EQ(dst.list_proposed(md.id).value().size(), 1u);
  EXPECT_EQ(dst.changes_since(md.id, 0, 1000).value().size(), src.changes_since(ms.id, 0, 1000).value().size());
  const auto rs = src.list_reports(ms.id, 0, std::nullopt, 100).value();
  const auto rd = dst.list_reports(md.id, 0, std::nullopt, 100).value();
  ASSERT_EQ(rd.size(), rs.size());
  for (std::size_t i = 0; i < rs.size(); ++i) EXPECT_EQ(rd[i].id, rs[i].id);
  EXPECT_TRUE(dst.find_token(std::string(64, 'a')).ok());
  EXPECT_EQ(dst.find_token(std::string(64, 'b')).status().code(), StatusCode::kNotFound);  // still revoked

  // The progress marker is gone, and PostgreSQL hands out ids past the copied ones.
  EXPECT_FALSE(pg->progress("test", "tokens").value().has_value());
  MismatchReport r = rs.front();
  r.report_uid = "after-migration";
  const auto added = pg->store().add_report(ms.id, r);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_GT(added->id, 7);
  MapInfo extra;
  extra.name = "extra";
  const auto created = pg->store().create_map(extra);
  ASSERT_TRUE(created.ok()) << created.status();
  EXPECT_GT(created->id, md.id);
  EXPECT_TRUE(pg->store().commit(ms.id, make_commit({0, 0}, 5, 77)).ok());
}

TEST_F(StoreMigrationTest, StoppedCopyResumesToTheSameResult) {
  auto pg = open_pg();
  ASSERT_NE(pg, nullptr);
  MigrationOptions stopped = options(2);
  stopped.stop_after_batches = 4;
  auto first = migrate_store(*source_, *pg, stopped);
  ASSERT_FALSE(first.ok());
  EXPECT_EQ(first.status().code(), StatusCode::kAborted) << first.status();
  // Half a copy: what committed is there, the rest is not.
  auto partial = digest_store(*pg, true);
  ASSERT_TRUE(partial.ok()) << partial.status();
  ASSERT_FALSE(partial->maps.empty());
  EXPECT_LT(partial->maps.size() == 2 ? partial->maps[1].versions : partial->maps[0].versions, counts_.versions);

  // A second kill, later, then the run to the end.
  stopped.stop_after_batches = 3;
  ASSERT_EQ(migrate_store(*source_, *pg, stopped).status().code(), StatusCode::kAborted);
  auto resumed = migrate_store(*source_, *pg, options(2));
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_GT(resumed->resumed_stages, 0u);
  // Resumption sends only what had not committed (batches of two, so at most one replayed row each).
  EXPECT_LT(resumed->versions, counts_.versions + 1 - 4);

  // The same store as an uninterrupted copy.
  auto straight_end = open_sqlite(dir_.file("straight.db"));
  ASSERT_TRUE(migrate_store(*source_, *straight_end, options(2)).ok());
  auto straight = digest_store(*straight_end, true);
  auto result = digest_store(*pg, true);
  ASSERT_TRUE(straight.ok() && result.ok());
  EXPECT_EQ(result->sha256, straight->sha256);
  EXPECT_EQ(result->sha256, resumed->source.sha256);
  EXPECT_EQ(result->maps[1].versions, counts_.versions);
}

TEST_F(StoreMigrationTest, RefusesADestinationWithOtherData) {
  auto other_end = open_sqlite(dir_.file("other.db"));
  MapInfo m;
  m.name = "district";
  m.origin = {1.0, 2.0, 3.0};
  ASSERT_TRUE(other_end->store().create_map(m).ok());
  auto run = migrate_store(*source_, *other_end, options());
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.status().code(), StatusCode::kFailedPrecondition) << run.status();
}

TEST_F(StoreMigrationTest, VerificationCatchesADestinationThatDiffers) {
  const std::string path = dir_.file("copy.db");
  auto copy = open_sqlite(path);
  ASSERT_TRUE(migrate_store(*source_, *copy, options()).ok());
  // A version row changed behind the store's back: a re-run skips it (same
  // hash, state and revision) but the digests must tell.
  {
    testing::RawDb raw(path);
    raw.exec("UPDATE tile_versions SET message = 'tampered' WHERE ix = 0 AND iy = 0 AND version = 2");
  }
  auto rerun = migrate_store(*source_, *copy, options());
  ASSERT_FALSE(rerun.ok());
  EXPECT_EQ(rerun.status().code(), StatusCode::kDataLoss) << rerun.status();
  EXPECT_NE(rerun.status().message().find("district"), std::string::npos) << rerun.status();
  // Restored, the copy verifies again.
  {
    testing::RawDb raw(path);
    raw.exec("UPDATE tile_versions SET message = 'seed 7' WHERE ix = 0 AND iy = 0 AND version = 2");
  }
  ASSERT_TRUE(migrate_store(*source_, *copy, options()).ok());
}

}  // namespace
}  // namespace fleetmap
