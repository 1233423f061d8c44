// Validity through the HTTP server: reports POSTed by robots are fused on
// arrival, the validity and flagged routes show the result, and publishing a
// new version of the tile resets it.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/api/api_test_support.hpp"

namespace fleetmap {
namespace {

using api::testing::make_blob;
using api::testing::make_test_map;
using api::testing::RunningServer;
using api::testing::TempDir;
using nlohmann::json;

json bad_report(const std::string& uid, int ix, int iy, std::int64_t observed_ms) {
  return {{"report_uid", uid},        {"ix", ix},
          {"iy", iy},                 {"tile_version", 1},
          {"observed_unix_ms", observed_ms}, {"points_in_tile", 1500},
          {"inlier_ratio", 0.15},     {"unexplained_ratio", 0.6},
          {"free_space_violation_ratio", 0.3}, {"pose_disagreement_m", 0.2},
          {"pose_std_m", 0.04},       {"detail_json", R"({"stamp_s": 12.5, "first_seen_s": 11.0})"}};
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

}  // namespace
}  // namespace fleetmap
