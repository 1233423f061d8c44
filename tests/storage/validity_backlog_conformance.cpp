// The fusion backlog (storage/tile_store.hpp, mapserver/validity_updater.hpp)
// on every backend: a stored report lists its tile until a fusion that saw it
// is stored, a fusion that failed after the report was acknowledged is done
// by the next backlog pass, several handles (servers) fusing one tile while
// reports arrive count every report once, and stores from before the backlog
// list their reported tiles when migrated.
#include <gtest/gtest.h>

#include <atomic>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "mapserver/validity_updater.hpp"
#include "tests/storage/store_test_util.hpp"
#include "tests/storage/tile_store_conformance.hpp"

namespace fleetmap::testing {
namespace {

MismatchReport broken_report(const std::string& uid, TileKey key, std::int64_t observed_unix_ms) {
  MismatchReport r;
  r.report_uid = uid;
  r.key = key;
  r.robot_id = "robot-" + uid;
  r.observed_unix_ms = observed_unix_ms;
  r.tile_version = 1;
  r.points_in_tile = 1500;
  r.inlier_ratio = 0.15;
  r.unexplained_ratio = 0.6;
  r.free_space_violation_ratio = 0.3;
  r.pose_disagreement_m = 0.2;
  r.pose_std_m = 0.04;
  r.author = "robot";
  return r;
}

// How many reports the stored validity of `key` was fused from (-1: none stored).
std::int64_t fused_report_count(TileStore& store, MapId map, TileKey key) {
  auto v = store.validity(map, key);
  if (!v.ok()) return -1;
  const auto j = nlohmann::json::parse(v->evidence_json, nullptr, false);
  if (!j.is_object() || !j.contains("reports")) return -1;
  return j["reports"]["total"].get<std::int64_t>();
}

TEST_P(TileStoreConformanceTest, FusionBacklogListsAReportedTileUntilAFusionThatSawItIsStored) {
  EXPECT_EQ(store_->fusion_backlog_generation(map_, {0, 0}).value(), 0);
  ASSERT_TRUE(store_->add_report(map_, broken_report("a", {0, 0}, 1000)).ok());
  EXPECT_EQ(store_->fusion_backlog_generation(map_, {0, 0}).value(), 1);
  // A retried upload stores nothing and lists nothing new.
  ASSERT_TRUE(store_->add_report(map_, broken_report("a", {0, 0}, 1000)).ok());
  EXPECT_EQ(store_->fusion_backlog_generation(map_, {0, 0}).value(), 1);
  ASSERT_TRUE(store_->add_report(map_, broken_report("b", {0, 0}, 2000)).ok());
  ASSERT_TRUE(store_->add_report(map_, broken_report("c", {3, -1}, 2000)).ok());
  EXPECT_EQ(store_->fusion_backlog_generation(map_, {0, 0}).value(), 2);

  auto listed = store_->list_fusion_backlog(map_, std::nullopt, 10);
  ASSERT_TRUE(listed.ok()) << listed.status();
  EXPECT_EQ(*listed, (std::vector<TileKey>{{0, 0}, {3, -1}}));
  EXPECT_EQ(*store_->list_fusion_backlog(map_, TileKey{0, 0}, 10), (std::vector<TileKey>{{3, -1}}));
  EXPECT_EQ(store_->list_fusion_backlog(map_, std::nullopt, 1)->size(), 1u);

  // A fusion that began before report "b" (generation 1) must not clear it.
  ASSERT_TRUE(store_->clear_fusion_backlog(map_, {0, 0}, 1).ok());
  EXPECT_EQ(store_->fusion_backlog_generation(map_, {0, 0}).value(), 2);
  ASSERT_TRUE(store_->clear_fusion_backlog(map_, {0, 0}, 2).ok());
  EXPECT_EQ(store_->fusion_backlog_generation(map_, {0, 0}).value(), 0);

  // The updater clears what it fuses.
  ASSERT_TRUE(store_->commit(map_, make_commit({3, -1}, std::nullopt, 1)).ok());
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {3, -1}, ValidityFusionSettings{}).ok());
  EXPECT_TRUE(store_->list_fusion_backlog(map_, std::nullopt, 10)->empty());

  // A new head lists a scored tile (its validity resets), not an unscored one.
  ASSERT_TRUE(store_->commit(map_, make_commit({3, -1}, 1, 2)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, std::nullopt, 3)).ok());
  EXPECT_EQ(*store_->list_fusion_backlog(map_, std::nullopt, 10), (std::vector<TileKey>{{3, -1}}));
}

TEST_P(TileStoreConformanceTest, AFusionThatFailedAfterItsReportWasStoredIsDoneByTheNextBacklogPass) {
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());
  ASSERT_TRUE(store_->add_report(map_, broken_report("a", {0, 0}, 1000)).ok());
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {0, 0}, ValidityFusionSettings{}).ok());
  EXPECT_EQ(fused_report_count(*store_, map_, {0, 0}), 1);

  // The validity table goes away between storing the report and fusing it.
  backend_->exec("ALTER TABLE tile_validity RENAME TO tile_validity_away");
  ASSERT_TRUE(store_->add_report(map_, broken_report("b", {0, 0}, 2000)).ok());
  EXPECT_FALSE(recompute_tile_validity(*store_, map_, {0, 0}, ValidityFusionSettings{}).ok());
  auto failed_pass = fuse_validity_backlog(*store_, map_, ValidityFusionSettings{}, 100);
  ASSERT_TRUE(failed_pass.ok()) << failed_pass.status();
  EXPECT_EQ(failed_pass->failed, 1u);
  EXPECT_FALSE(failed_pass->first_error.ok());
  backend_->exec("ALTER TABLE tile_validity_away RENAME TO tile_validity");

  EXPECT_EQ(fused_report_count(*store_, map_, {0, 0}), 1);  // lagging
  auto pass = fuse_validity_backlog(*store_, map_, ValidityFusionSettings{}, 100);
  ASSERT_TRUE(pass.ok()) << pass.status();
  EXPECT_EQ(pass->fused, 1u);
  EXPECT_EQ(pass->failed, 0u);
  EXPECT_EQ(fused_report_count(*store_, map_, {0, 0}), 2);
  EXPECT_TRUE(store_->list_fusion_backlog(map_, std::nullopt, 10)->empty());
}

TEST_P(TileStoreConformanceTest, TwoServersFusingOneTileWhileReportsArriveCountEachReportOnce) {
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  TileStore* handles[2] = {store_.get(), other.get()};
  constexpr int kWriters = 2, kReportsPerWriter = 25;
  std::atomic<int> writers_left{kWriters};
  std::atomic<int> errors{0};
  std::vector<std::thread> threads;
  for (int w = 0; w < kWriters; ++w) {
    threads.emplace_back([&, w] {
      for (int i = 0; i < kReportsPerWriter; ++i) {
        const std::string uid = std::to_string(w) + "-" + std::to_string(i);
        if (!handles[w]->add_report(map_, broken_report(uid, {0, 0}, 1000 + i)).ok()) ++errors;
      }
      --writers_left;
    });
  }
  // Each "server" fuses the tile as its own uploads would, while they arrive.
  for (int f = 0; f < 2; ++f) {
    threads.emplace_back([&, f] {
      while (writers_left.load() > 0) {
        if (!recompute_tile_validity(*handles[f], map_, {0, 0}, ValidityFusionSettings{}).ok()) ++errors;
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(errors.load(), 0);
  for (TileStore* h : handles) ASSERT_TRUE(fuse_validity_backlog(*h, map_, ValidityFusionSettings{}, 100).ok());

  EXPECT_EQ(fused_report_count(*store_, map_, {0, 0}), kWriters * kReportsPerWriter);
  EXPECT_TRUE(store_->list_fusion_backlog(map_, std::nullopt, 10)->empty());
  // The stored score is what one fusion of every report gives.
  const double stored = store_->validity(map_, {0, 0})->score;
  auto fresh = recompute_tile_validity(*other, map_, {0, 0}, ValidityFusionSettings{});
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_DOUBLE_EQ(fresh->validity.score, stored);
}

TEST_P(TileStoreConformanceTest, MigratingAStoreFromBeforeTheBacklogListsItsReportedTiles) {
  ASSERT_TRUE(store_->add_report(map_, broken_report("a", {1, 2}, 1000)).ok());
  ASSERT_TRUE(store_->add_report(map_, broken_report("b", {1, 2}, 1000)).ok());
  ASSERT_TRUE(store_->add_report(map_, broken_report("c", {-4, 0}, 1000)).ok());
  store_.reset();
  // The store as schema version 2 left it.
  backend_->exec("DROP TABLE tile_fusion_backlog");
  backend_->exec("UPDATE schema_version SET version = 2");
  store_ = open_handle();
  ASSERT_NE(store_, nullptr);
  EXPECT_EQ(backend_->int_value("SELECT version FROM schema_version"), 3);
  EXPECT_EQ(*store_->list_fusion_backlog(map_, std::nullopt, 10), (std::vector<TileKey>{{-4, 0}, {1, 2}}));
}

}  // namespace
}  // namespace fleetmap::testing
