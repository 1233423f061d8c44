// Validity through the HTTP server: reports POSTed by robots are fused on
// arrival, the validity and flagged routes show the result, publishing a new
// version of the tile resets it, and a fusion that failed after the report
// was acknowledged is done later without a new report.
#include <gtest/gtest.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <thread>

#include "tests/api/api_test_support.hpp"
#include "tests/storage/store_test_util.hpp"

namespace fleetmap {
namespace {

using api::testing::make_blob;
using api::testing::make_test_map;
using api::testing::RunningServer;
using api::testing::TempDir;
using fleetmap::testing::RawDb;
using nlohmann::json;

json bad_report(const std::string& uid, int ix, int iy, std::int64_t observed_ms) {
  return {{"report_uid", uid},
          {"ix", ix},
          {"iy", iy},
          {"tile_version", 1},
          {"observed_unix_ms", observed_ms},
          {"points_in_tile", 1500},
          {"inlier_ratio", 0.15},
          {"unexplained_ratio", 0.6},
          {"free_space_violation_ratio", 0.3},
          {"pose_disagreement_m", 0.2},
          {"pose_std_m", 0.04},
          {"detail_json", R"({"stamp_s": 12.5, "first_seen_s": 11.0})"}};
}

json get_json(httplib::Client& c, const std::string& path) {
  auto res = c.Get(path);
  EXPECT_TRUE(res);
  if (!res) return json();
  EXPECT_EQ(res->status, 200) << path << ": " << res->body;
  return json::parse(res->body);
}

TEST(ValidityServer, PostedReportsFlagTheTileAndAPublishedVersionClearsIt) {
  TempDir dir;
  auto map = make_test_map(dir.file("map.db"));
  api::ApiServerSettings settings;
  RunningServer server(map.store, settings);
  auto robot = server.client(map.robot);
  auto reader = server.client(map.reader);
  auto op = server.client(map.op);

  // One bad report: stored and scored, not flagged.
  auto res = robot.Post("/api/v1/maps/demo/reports", bad_report("r-1", 2, 1, 1'000'000).dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  json answer = json::parse(res->body);
  ASSERT_EQ(answer["validity"]["tiles"].size(), 1u);
  EXPECT_FALSE(answer["validity"]["tiles"][0]["flagged"].get<bool>());
  EXPECT_TRUE(get_json(reader, "/api/v1/maps/demo/flagged")["tiles"].empty());

  // Two more from the robot: now flagged, visible on both routes and the tile.
  const json batch = {{"reports", {bad_report("r-2", 2, 1, 1'001'000), bad_report("r-3", 2, 1, 1'002'000)}}};
  res = robot.Post("/api/v1/maps/demo/reports", batch.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  answer = json::parse(res->body);
  EXPECT_EQ(answer["validity"]["newly_flagged"], 1);
  const json flagged = get_json(reader, "/api/v1/maps/demo/flagged");
  ASSERT_EQ(flagged["tiles"].size(), 1u) << flagged.dump();
  EXPECT_EQ(flagged["tiles"][0]["ix"], 2);
  EXPECT_EQ(flagged["tiles"][0]["iy"], 1);
  EXPECT_LT(flagged["tiles"][0]["score"].get<double>(), 0.5);
  const json tile = get_json(reader, "/api/v1/maps/demo/tiles/2/1");
  EXPECT_TRUE(tile["validity"]["flagged"].get<bool>());
  EXPECT_EQ(get_json(reader, "/api/v1/maps/demo/validity")["count"], 1);

  // An operator publishes a new version of the tile: it starts fresh.
  res = op.Post("/api/v1/maps/demo/tiles/2/1/versions?based_on_version=1", make_blob({2, 1}, 150, 9),
                "application/octet-stream");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  EXPECT_FALSE(json::parse(res->body)["validity"]["tiles"][0]["flagged"].get<bool>());
  EXPECT_TRUE(get_json(reader, "/api/v1/maps/demo/flagged")["tiles"].empty());
  const json reset = get_json(reader, "/api/v1/maps/demo/tiles/2/1");
  EXPECT_DOUBLE_EQ(reset["validity"]["score"].get<double>(), 1.0);

  // A rollback to v1 is a new version (v3) too: old reports stay about v1.
  res = op.Post("/api/v1/maps/demo/tiles/2/1/rollback", json{{"to_version", 1}, {"based_on_version", 2}}.dump(),
                "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  EXPECT_TRUE(get_json(reader, "/api/v1/maps/demo/flagged")["tiles"].empty());
}

// How many reports the stored validity of `key` was fused from, waiting up to
// `wait` for it to reach `want` (-1: never scored).
std::int64_t fused_reports(TileStore& store, MapId map, TileKey key, std::int64_t want,
                           std::chrono::milliseconds wait) {
  const auto deadline = std::chrono::steady_clock::now() + wait;
  for (;;) {
    std::int64_t count = -1;
    if (auto v = store.validity(map, key); v.ok()) {
      const json j = json::parse(v->evidence_json, nullptr, false);
      if (j.is_object() && j.contains("reports")) count = j["reports"]["total"].get<std::int64_t>();
    }
    if (count == want || std::chrono::steady_clock::now() >= deadline) return count;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

// The database loses the validity table between storing a report and fusing
// it (as a restart between the two statements would): the upload is
// acknowledged, and the next server to start fuses it with no new report.
TEST(ValidityServer, AnAcknowledgedReportWhoseFusionFailedIsFusedWithoutANewReport) {
  TempDir dir;
  const std::string db = dir.file("map.db");
  auto map = make_test_map(db);
  api::ApiServerSettings settings;
  {
    RunningServer server(map.store, settings);
    auto robot = server.client(map.robot);
    RawDb(db).exec("ALTER TABLE tile_validity RENAME TO tile_validity_away");
    auto res = robot.Post("/api/v1/maps/demo/reports", bad_report("r-1", 2, 1, 1'000'000).dump(), "application/json");
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200) << res->body;
    const json answer = json::parse(res->body);
    EXPECT_EQ(answer["stored"], 1);
    EXPECT_TRUE(answer["validity"].contains("error")) << answer.dump();
    server.stop();
    RawDb(db).exec("ALTER TABLE tile_validity_away RENAME TO tile_validity");
  }
  EXPECT_EQ(fused_reports(*map.store, map.map.id, {2, 1}, 1, std::chrono::milliseconds(0)), -1);  // lagging

  RunningServer restarted(map.store, settings);
  EXPECT_EQ(fused_reports(*map.store, map.map.id, {2, 1}, 1, std::chrono::seconds(5)), 1);
}

// While the server runs, its timer retries the fusion once the database is back.
TEST(ValidityServer, TheBacklogSweepFusesAFailedReportWhileTheServerRuns) {
  TempDir dir;
  const std::string db = dir.file("map.db");
  auto map = make_test_map(db);
  api::ApiServerSettings settings;
  settings.validity_sweep_interval_s = 0.05;
  RunningServer server(map.store, settings);
  auto robot = server.client(map.robot);
  RawDb(db).exec("ALTER TABLE tile_validity RENAME TO tile_validity_away");
  const json batch = {{"reports", {bad_report("r-1", 2, 1, 1'000'000), bad_report("r-2", 2, 1, 1'001'000)}}};
  auto res = robot.Post("/api/v1/maps/demo/reports", batch.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_TRUE(json::parse(res->body)["validity"]["retried_later"].get<bool>());
  std::this_thread::sleep_for(std::chrono::milliseconds(150));  // passes fail meanwhile
  RawDb(db).exec("ALTER TABLE tile_validity_away RENAME TO tile_validity");
  EXPECT_EQ(fused_reports(*map.store, map.map.id, {2, 1}, 2, std::chrono::seconds(5)), 2);
  // The backlog row is cleared after the validity is written, in its own
  // statement (only if no report came meanwhile): wait for it too.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!map.store->list_fusion_backlog(map.map.id, std::nullopt, 10)->empty() &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(map.store->list_fusion_backlog(map.map.id, std::nullopt, 10)->empty());
}

}  // namespace
}  // namespace fleetmap
