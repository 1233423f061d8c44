// The HTTP API's writes end to end: commits and conflicts, publication,
// rejection, rollback and history, new tiles, reports idempotent by uid,
// oversized bodies, validity and flagged tiles.
#include <nlohmann/json.hpp>
#include <string>

#include "tests/api/api_server_fixture.hpp"

namespace fleetmap::api {
namespace {

using nlohmann::json;
using testing::ApiServerTest;

TEST_F(ApiServerTest, CommitConflictPublishRejectRollbackAndHistory) {
  auto op = server_->client(map_.op);
  const std::string path = "/api/v1/maps/demo/tiles/1/2/versions";
  const std::string v2 = testing::make_blob({1, 2}, 300, 2);

  // Readers and robots may not commit.
  auto robot = server_->client(map_.robot);
  auto res = robot.Post(path + "?based_on_version=1", v2, "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  EXPECT_EQ(error_code(res), "PERMISSION_DENIED");

  res = op.Post(path + "?based_on_version=1&message=fix%20wall", v2, "application/octet-stream");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  json j = body(res);
  EXPECT_EQ(j["version"], 2);
  EXPECT_EQ(j["author"], "alice");  // attributed to the token
  EXPECT_EQ(j["message"], "fix wall");
  EXPECT_EQ(j["point_count"], 300);
  EXPECT_EQ(res->get_header_value("Location"), "/api/v1/maps/demo/tiles/1/2/versions/2/blob");

  // Based on a stale head: 409 with the current head in the body.
  res = op.Post(path + "?based_on_version=1", testing::make_blob({1, 2}, 50, 3), "application/octet-stream");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 409);
  j = body(res);
  EXPECT_EQ(j["error"]["code"], "ABORTED");
  EXPECT_EQ(j["current_head"]["version"], 2);
  EXPECT_EQ(j["current_head"]["author"], "alice");

  // Missing based_on_version, wrong key in the blob, garbage body.
  res = op.Post(path, v2, "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  res = op.Post(path + "?based_on_version=2", testing::make_blob({3, 3}, 10, 1), "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  res = op.Post(path + "?based_on_version=2", std::string("not a tile"), "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);

  // A proposed version waits, then is published; another is rejected.
  res = op.Post(path + "?based_on_version=2&state=proposed&source=repair", testing::make_blob({1, 2}, 80, 4),
                "application/octet-stream");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  EXPECT_EQ(body(res)["state"], "proposed");
  res = op.Get("/api/v1/maps/demo/proposed");
  ASSERT_TRUE(res);
  ASSERT_EQ(body(res)["versions"].size(), 1u);
  res = op.Get("/api/v1/maps/demo/tiles/1/2/blob");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Version"), "2");  // not yet the head
  res = op.Post("/api/v1/maps/demo/tiles/1/2/versions/3/publish", "", "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(body(res)["state"], "published");
  res = op.Post(path + "?based_on_version=3&state=proposed", testing::make_blob({1, 2}, 90, 5),
                "application/octet-stream");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201);
  res = op.Post("/api/v1/maps/demo/tiles/1/2/versions/4/reject", R"({"reason": "seams"})", "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(body(res)["state"], "rejected");

  // Rollback to version 1, based on the head (3); a stale base conflicts.
  res = op.Post("/api/v1/maps/demo/tiles/1/2/rollback", R"({"to_version": 1, "based_on_version": 2})",
                "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(body(res)["current_head"]["version"], 3);
  res = op.Post("/api/v1/maps/demo/tiles/1/2/rollback", R"({"to_version": 1, "based_on_version": 3})",
                "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  j = body(res);
  EXPECT_EQ(j["version"], 5);
  EXPECT_EQ(j["rollback_of"], 1);
  res = op.Post("/api/v1/maps/demo/tiles/1/2/rollback", "{bad json", "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);

  // The head's bytes are version 1's again.
  auto head = op.Get("/api/v1/maps/demo/tiles/1/2/blob");
  auto v1 = op.Get("/api/v1/maps/demo/tiles/1/2/versions/1/blob");
  ASSERT_TRUE(head && v1);
  EXPECT_EQ(head->body, v1->body);

  res = op.Get("/api/v1/maps/demo/tiles/1/2/history");
  ASSERT_TRUE(res);
  j = body(res);
  ASSERT_EQ(j["versions"].size(), 5u);
  EXPECT_EQ(j["versions"][0]["author"], "survey");
  EXPECT_EQ(j["versions"][1]["author"], "alice");
  EXPECT_EQ(j["versions"][3]["state"], "rejected");

  // The change feed: revisions 13 (v2), 14 (v3 published), 15 (rollback), paged.
  res = op.Get("/api/v1/maps/demo/changes?since=12&limit=2");
  ASSERT_TRUE(res);
  j = body(res);
  ASSERT_EQ(j["changes"].size(), 2u);
  EXPECT_TRUE(j["has_more"].get<bool>());
  EXPECT_EQ(j["next_since"], 14);
  EXPECT_EQ(j["current_revision"], 15);
  res = op.Get("/api/v1/maps/demo/changes?since=14");
  ASSERT_TRUE(res);
  j = body(res);
  ASSERT_EQ(j["changes"].size(), 1u);
  EXPECT_FALSE(j["has_more"].get<bool>());
  EXPECT_EQ(j["changes"][0]["version"], 5);
}

TEST_F(ApiServerTest, NewTileNeedsBasedOnNone) {
  auto op = server_->client(map_.op);
  const std::string blob = testing::make_blob({7, 7}, 20, 1);
  auto res = op.Post("/api/v1/maps/demo/tiles/7/7/versions?based_on_version=1", blob, "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 409);
  EXPECT_TRUE(body(res)["current_head"].is_null());
  res = op.Post("/api/v1/maps/demo/tiles/7/7/versions?based_on_version=none", blob, "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 201);
  res = op.Post("/api/v1/maps/demo/tiles/7/7/versions?based_on_version=none", blob, "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(body(res)["current_head"]["version"], 1);
}

TEST_F(ApiServerTest, ReportsInAndOutIdempotentByUid) {
  auto robot = server_->client(map_.robot);
  const json batch = {{"reports",
                       {{{"report_uid", "r-1"}, {"ix", 1}, {"iy", 1}, {"inlier_ratio", 0.4}, {"tile_version", 1}},
                        {{"report_uid", "r-2"}, {"ix", 2}, {"iy", 1}, {"inlier_ratio", 0.9}}}}};
  auto res = robot.Post("/api/v1/maps/demo/reports", batch.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(body(res)["stored"], 2);
  // The same batch again (a retry after a lost answer): nothing new stored.
  res = robot.Post("/api/v1/maps/demo/reports", batch.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(body(res)["duplicates"], 2);

  // A reader may list but not post.
  auto reader = server_->client(map_.reader);
  res = reader.Post("/api/v1/maps/demo/reports", batch.dump(), "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  res = reader.Get("/api/v1/maps/demo/reports");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  json j = body(res);
  ASSERT_EQ(j["reports"].size(), 2u);
  EXPECT_EQ(j["reports"][0]["author"], "robot-7");
  EXPECT_EQ(j["reports"][0]["robot_id"], "robot-7");
  res = reader.Get("/api/v1/maps/demo/reports?ix=2&iy=1");
  ASSERT_TRUE(res);
  EXPECT_EQ(body(res)["reports"].size(), 1u);
  res = reader.Get("/api/v1/maps/demo/reports?after_id=" + std::to_string(j["reports"][0]["id"].get<int>()));
  ASSERT_TRUE(res);
  EXPECT_EQ(body(res)["reports"].size(), 1u);

  // Bad JSON, a bad field, an invalid ratio: 400, and nothing of the batch stored.
  res = robot.Post("/api/v1/maps/demo/reports", "{\"reports\": [", "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "INVALID_ARGUMENT");
  const json bad = {{"reports", {{{"report_uid", "r-3"}, {"ix", 0}, {"iy", 0}}, {{"report_uid", "r-4"}, {"ix", "x"}}}}};
  res = robot.Post("/api/v1/maps/demo/reports", bad.dump(), "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  res = robot.Post("/api/v1/maps/demo/reports", R"({"report_uid": "r-5", "ix": 0, "iy": 0, "inlier_ratio": 1.5})",
                   "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  res = reader.Get("/api/v1/maps/demo/reports");
  ASSERT_TRUE(res);
  EXPECT_EQ(body(res)["reports"].size(), 2u);
}

TEST_F(ApiServerTest, OversizedBodyIs413) {
  auto op = server_->client(map_.op);
  const std::string huge(2u << 20, 'x');  // max_body_bytes = 1 MiB
  auto res = op.Post("/api/v1/maps/demo/tiles/0/0/versions?based_on_version=1", huge, "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413) << res->body;
  EXPECT_EQ(error_code(res), "PAYLOAD_TOO_LARGE");
}

TEST_F(ApiServerTest, ValidityAndFlaggedTiles) {
  TileValidity v;
  v.key = {3, 2};
  v.score = 0.2;
  v.flagged = true;
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, v).ok());
  v.key = {0, 0};
  v.score = 0.95;
  v.flagged = false;
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, v).ok());

  auto c = server_->client(map_.reader);
  auto res = c.Get("/api/v1/maps/demo/validity");
  ASSERT_TRUE(res);
  EXPECT_EQ(body(res)["count"], 2);
  res = c.Get("/api/v1/maps/demo/flagged");
  ASSERT_TRUE(res);
  json j = body(res);
  ASSERT_EQ(j["count"], 1);
  EXPECT_EQ(j["tiles"][0]["ix"], 3);
  EXPECT_DOUBLE_EQ(j["tiles"][0]["score"].get<double>(), 0.2);
  res = c.Get("/api/v1/maps/demo/validity?flagged_only=maybe");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);

  // Validity rides beside the blob: headers change, the ETag does not.
  auto blob = c.Get("/api/v1/maps/demo/tiles/3/2/blob");
  ASSERT_TRUE(blob);
  EXPECT_EQ(blob->get_header_value("X-Fleetmap-Flagged"), "1");
  res = c.Get("/api/v1/maps/demo/tiles/3/2");
  ASSERT_TRUE(res);
  j = body(res);
  EXPECT_TRUE(j["validity"]["flagged"].get<bool>());
  EXPECT_EQ(blob->get_header_value("ETag"), "\"" + j["content_hash"].get<std::string>() + "\"");
}

}  // namespace
}  // namespace fleetmap::api
