// The validity updater end to end through a real SQLite store: reports
// stored, tiles re-fused, validity written with its evidence, reset when a
// new version is published.
#include "mapserver/validity_updater.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "mapserver/validity_confirmation.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"
#include "tests/mapserver/validity_test_reports.hpp"

namespace fleetmap {
namespace {

using testing::kT0Ms;
using testing::scripted_report;

std::string blob_for(TileKey key, unsigned seed) {
  TileCloud cloud;
  cloud.key = key;
  for (unsigned i = 0; i < 20; ++i) cloud.points.push_back({0.5f * static_cast<float>(i), 1.0f * seed, 0.0f, 0.0f});
  return encode_tile(cloud).value();
}

class ValidityUpdaterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (std::filesystem::temp_directory_path() / "fleetmap_validity_XXXXXX").string();
    ASSERT_NE(::mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
    auto store = open_store(dir_ + "/map.db");
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
    MapInfo info;
    info.name = "m";
    map_ = store_->create_map(info)->id;
    for (TileKey k : {TileKey{1, 1}, TileKey{2, 1}}) ASSERT_TRUE(commit(k, std::nullopt, 1).ok());
  }
  void TearDown() override {
    store_.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  Result<TileVersionInfo> commit(TileKey key, std::optional<std::int64_t> based_on, unsigned seed,
                                 VersionState state = VersionState::kPublished) {
    CommitRequest c;
    c.key = key;
    c.based_on_version = based_on;
    c.blob = blob_for(key, seed);
    c.point_count = 20;
    c.author = "tester";
    c.state = state;
    return store_->commit(map_, c);
  }
  void add(const MismatchReport& r) { ASSERT_TRUE(store_->add_report(map_, r).ok()); }

  std::string dir_;
  std::unique_ptr<TileStore> store_;
  MapId map_ = 0;
};

TEST_F(ValidityUpdaterTest, ReportsFlagTheTileAndTheEvidenceSaysWhy) {
  add(scripted_report("a1", "robot-a", kT0Ms, true));
  auto one = update_tile_validity(*store_, map_, {{1, 1}}, {});
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(one->flagged, 0u);
  EXPECT_FALSE(store_->validity(map_, {1, 1})->flagged);

  add(scripted_report("b1", "robot-b", kT0Ms + 1000, true));
  add(scripted_report("a2", "robot-a", kT0Ms + 2000, true));
  add(scripted_report("g1", "robot-a", kT0Ms + 2000, false, {2, 1}));
  auto updated = update_tile_validity(*store_, map_, {{1, 1}, {2, 1}, {1, 1}}, {});
  ASSERT_TRUE(updated.ok()) << updated.status();
  ASSERT_EQ(updated->tiles.size(), 2u);  // duplicates recomputed once
  EXPECT_EQ(updated->flagged, 1u);
  EXPECT_EQ(updated->newly_flagged, 1u);

  auto v = store_->validity(map_, {1, 1});
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_TRUE(v->flagged);
  EXPECT_LT(v->score, 0.35);
  EXPECT_GT(v->updated_unix_ms, 0);
  const auto e = nlohmann::json::parse(v->evidence_json);
  EXPECT_EQ(e["rule"], kValidityRuleVersion);
  EXPECT_EQ(e["tile_version"], 1);
  EXPECT_EQ(e["reports"]["counted"], 3);
  EXPECT_EQ(e["robots"], 2);
  EXPECT_EQ(e["points"], 3000);
  EXPECT_GT(e["last_report_id"].get<std::int64_t>(), 0);
  EXPECT_EQ(e["flagged_at_observed_unix_ms"], kT0Ms + 1000);
  EXPECT_DOUBLE_EQ(e["thresholds"]["flag_below"].get<double>(), 0.5);

  auto listed = store_->list_validity(map_, /*flagged_only=*/true);
  ASSERT_EQ(listed->size(), 1u);
  EXPECT_EQ((*listed)[0].key, (TileKey{1, 1}));
  EXPECT_FALSE(store_->validity(map_, {2, 1})->flagged);

  // Idempotent: recomputing changes nothing.
  auto again = update_tile_validity(*store_, map_, {{1, 1}}, {});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->newly_flagged, 0u);
  EXPECT_DOUBLE_EQ(store_->validity(map_, {1, 1})->score, v->score);
}

TEST_F(ValidityUpdaterTest, PublishingANewVersionStartsItFresh) {
  for (int i = 0; i < 3; ++i) {
    add(scripted_report("b" + std::to_string(i), i % 2 ? "robot-a" : "robot-b", kT0Ms + i * 1000, true));
  }
  ASSERT_TRUE(update_tile_validity(*store_, map_, {{1, 1}}, {}).ok());
  ASSERT_TRUE(store_->validity(map_, {1, 1})->flagged);

  // A proposal does not change the head: still flagged.
  ASSERT_TRUE(commit({1, 1}, 1, 2, VersionState::kProposed).ok());
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {1, 1}, {}).ok());
  EXPECT_TRUE(store_->validity(map_, {1, 1})->flagged);

  // Publishing it (v2) resets the tile: the old reports were about v1.
  ASSERT_TRUE(store_->publish_version(map_, {1, 1}, 2, "reviewer").ok());
  auto reset = recompute_tile_validity(*store_, map_, {1, 1}, {});
  ASSERT_TRUE(reset.ok()) << reset.status();
  EXPECT_TRUE(reset->was_flagged);
  EXPECT_FALSE(reset->validity.flagged);
  EXPECT_DOUBLE_EQ(store_->validity(map_, {1, 1})->score, 1.0);
  EXPECT_EQ(reset->fusion.reports_other_version, 3u);

  // New bad reports against v2 count again.
  for (int i = 0; i < 2; ++i) {
    add(scripted_report("v2b" + std::to_string(i), "robot-c", kT0Ms + 10'000 + i, true, {1, 1}, 2));
  }
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {1, 1}, {}).ok());
  EXPECT_TRUE(store_->validity(map_, {1, 1})->flagged);
}

TEST_F(ValidityUpdaterTest, UpdateAllFindsEveryReportedOrScoredTile) {
  add(scripted_report("x1", "robot-a", kT0Ms, true, {2, 1}));
  add(scripted_report("x2", "robot-b", kT0Ms + 1, true, {2, 1}));
  add(scripted_report("y1", "robot-a", kT0Ms, true, {7, 7}, 0));  // a tile the map does not have
  add(scripted_report("y2", "robot-b", kT0Ms + 1, true, {7, 7}, 0));
  ASSERT_TRUE(store_->put_validity(map_, {{1, 1}, 0.2, true, "{}", 0}).ok());  // hand-written, no reports
  auto all = update_all_validity(*store_, map_, {});
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->tiles.size(), 3u);
  EXPECT_TRUE(store_->validity(map_, {2, 1})->flagged);
  EXPECT_TRUE(store_->validity(map_, {7, 7})->flagged);   // the world has something the map lacks
  EXPECT_FALSE(store_->validity(map_, {1, 1})->flagged);  // no evidence: intact
  EXPECT_EQ(all->unflagged, 1u);
}

TEST_F(ValidityUpdaterTest, ANewerFusionFromAnotherProcessIsNotOverwritten) {
  add(scripted_report("a1", "robot-a", kT0Ms, true));
  // Another server fused more reports (a larger last_report_id) for v1.
  const std::string newer =
      std::string(R"({"rule":")") + kValidityRuleVersion + R"(","tile_version":1,"last_report_id":999999})";
  ASSERT_TRUE(store_->put_validity(map_, {{1, 1}, 0.3, true, newer, 0}).ok());
  auto change = recompute_tile_validity(*store_, map_, {1, 1}, {});
  ASSERT_TRUE(change.ok());
  EXPECT_FALSE(change->written);
  EXPECT_TRUE(store_->validity(map_, {1, 1})->flagged);
  EXPECT_EQ(store_->validity(map_, {1, 1})->evidence_json, newer);
}

TEST_F(ValidityUpdaterTest, AnOperatorVerdictSupersedesEarlierReports) {
  for (int i = 0; i < 3; ++i) {
    add(scripted_report("b" + std::to_string(i), i % 2 ? "robot-a" : "robot-b", kT0Ms + i * 1000, true));
  }
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {1, 1}, {}).ok());
  ASSERT_TRUE(store_->validity(map_, {1, 1})->flagged);
  // "Checked on site, the map is right" (as api/routes_validity_override.cpp writes it),
  // stamped after every stored report was received.
  auto reports = store_->list_reports(map_, 0, TileKey{1, 1}, 100);
  ASSERT_TRUE(reports.ok());
  const std::int64_t verdict_ms = reports->back().received_unix_ms + 1;
  ASSERT_TRUE(
      store_
          ->put_validity(
              map_, {{1, 1}, 1.0, false, R"({"source":"operator","author":"alice","reason":"checked"})", verdict_ms})
          .ok());
  // Recomputing (e.g. on a report for another robot's pass) keeps the verdict:
  // the three earlier reports no longer count.
  auto kept = recompute_tile_validity(*store_, map_, {1, 1}, {});
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_FALSE(kept->validity.flagged);
  EXPECT_EQ(kept->fusion.reports_counted, 0u);
  const auto e = nlohmann::json::parse(kept->validity.evidence_json);
  EXPECT_EQ(e["operator_override"]["author"], "alice");
  EXPECT_EQ(e["operator_override"]["at_unix_ms"], verdict_ms);
  // ... and again, from this rule's own evidence.
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {1, 1}, {}).ok());
  EXPECT_FALSE(store_->validity(map_, {1, 1})->flagged);
}

// A repair that found the flagged head right (mapserver/validity_confirmation.hpp):
// the flag clears, the reports before it no longer count, the comparison
// stays in the evidence, and the next robot's reports count from scratch.
TEST_F(ValidityUpdaterTest, ARepairConfirmationStartsTheHeadFresh) {
  for (int i = 0; i < 3; ++i) add(scripted_report("c" + std::to_string(i), "robot-a", kT0Ms + i * 1000, true));
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {1, 1}, {}).ok());
  ASSERT_TRUE(store_->validity(map_, {1, 1})->flagged);
  auto reports = store_->list_reports(map_, 0, TileKey{1, 1}, 100);
  ASSERT_TRUE(reports.ok());
  const std::int64_t at_ms = reports->back().received_unix_ms + 1;

  // Only for the head the comparison was made on, with evidence that is an object.
  EXPECT_EQ(confirm_tile_head(*store_, map_, {1, 1}, 2, "repair", "{}", at_ms).status().code(), StatusCode::kAborted);
  EXPECT_EQ(confirm_tile_head(*store_, map_, {1, 1}, 1, "repair", "[1]", at_ms).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(confirm_tile_head(*store_, map_, {1, 1}, 1, "", "{}", at_ms).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(confirm_tile_head(*store_, map_, {7, 7}, 1, "repair", "{}", at_ms).status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(store_->validity(map_, {1, 1})->flagged);

  auto confirmed = confirm_tile_head(*store_, map_, {1, 1}, 1, "repair", R"({"head":{"confirm":true}})", at_ms);
  ASSERT_TRUE(confirmed.ok()) << confirmed.status();
  EXPECT_FALSE(store_->validity(map_, {1, 1})->flagged);
  EXPECT_DOUBLE_EQ(store_->validity(map_, {1, 1})->score, 1.0);

  // The fusion keeps it (the three condemning reports came before it) and carries it.
  auto kept = recompute_tile_validity(*store_, map_, {1, 1}, {});
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_FALSE(kept->validity.flagged);
  EXPECT_DOUBLE_EQ(kept->validity.score, 1.0);
  EXPECT_EQ(kept->fusion.reports_counted, 0u);
  auto e = nlohmann::json::parse(kept->validity.evidence_json);
  EXPECT_EQ(e["repair_confirmation"]["at_unix_ms"], at_ms);
  EXPECT_EQ(e["repair_confirmation"]["tile_version"], 1);
  EXPECT_EQ(e["repair_confirmation"]["evidence"]["head"]["confirm"], true);
  ASSERT_TRUE(recompute_tile_validity(*store_, map_, {1, 1}, {}).ok());
  EXPECT_FALSE(store_->validity(map_, {1, 1})->flagged);

  // Reports received after it count: a tile that is broken after all is flagged again.
  std::this_thread::sleep_for(std::chrono::milliseconds(5));  // received strictly after the confirmation
  for (int i = 0; i < 3; ++i) add(scripted_report("d" + std::to_string(i), "robot-b", kT0Ms + 10000 + i * 1000, true));
  auto again = recompute_tile_validity(*store_, map_, {1, 1}, {});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->fusion.reports_counted, 3u);
  EXPECT_TRUE(again->validity.flagged);

  // A new head starts fresh by itself; the old confirmation no longer applies.
  ASSERT_TRUE(commit({1, 1}, 1, 7).ok());
  auto moved = recompute_tile_validity(*store_, map_, {1, 1}, {});
  ASSERT_TRUE(moved.ok());
  EXPECT_FALSE(nlohmann::json::parse(moved->validity.evidence_json).contains("repair_confirmation"));
}

TEST_F(ValidityUpdaterTest, BadSettingsAndMissingMapsAreErrors) {
  ValidityFusionSettings bad;
  bad.flag_below = 0.9;
  EXPECT_EQ(update_tile_validity(*store_, map_, {{1, 1}}, bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(update_tile_validity(*store_, 999, {{1, 1}}, {}).status().code(), StatusCode::kNotFound);
}

TEST(ValidityReportKeys, AreDistinctAndSorted) {
  const std::vector<MismatchReport> reports = {scripted_report("a", "r", 0, true, {2, 0}),
                                               scripted_report("b", "r", 0, true, {1, 5}),
                                               scripted_report("c", "r", 0, true, {2, 0})};
  EXPECT_EQ(report_tile_keys(reports), (std::vector<TileKey>{{1, 5}, {2, 0}}));
}

}  // namespace
}  // namespace fleetmap
