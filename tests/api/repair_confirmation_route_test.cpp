// POST /maps/{map}/tiles/{ix}/{iy}/versions/{v}/confirm end to end
// (api/routes_repair_confirmation.cpp): only an operator may confirm, and the
// caller is refused before the body is read; a confirmation of another
// version than the head is a 409 with the head; bad bodies are clear 4xx;
// a good one clears the flag and the reports before it no longer count.
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "tests/api/api_server_fixture.hpp"
#include "tests/api/raw_http.hpp"

namespace fleetmap::api {
namespace {

using nlohmann::json;
using testing::ApiServerTest;

constexpr const char* kConfirm = "/api/v1/maps/demo/tiles/1/1/versions/1/confirm";

std::int64_t wall_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// A pass whose scans do not match tile (1,1) (tests/mapserver/validity_test_reports.hpp's "bad").
json bad_report(const std::string& uid) {
  return {{"report_uid", uid},
          {"ix", 1},
          {"iy", 1},
          {"observed_unix_ms", wall_ms()},
          {"tile_version", 1},
          {"points_in_tile", 1000},
          {"inlier_ratio", 0.2},
          {"unexplained_ratio", 0.5},
          {"free_space_violation_ratio", 0.3},
          {"pose_disagreement_m", 0.1},
          {"pose_std_m", 0.05}};
}

class RepairConfirmationRouteTest : public ApiServerTest {
 protected:
  // A request that announces a body of `content_length` bytes and sends none:
  // the answer comes at once only when the server does not wait for it.
  std::string headers_only(const std::string& token, std::size_t content_length,
                           std::chrono::milliseconds wait = std::chrono::milliseconds(3000)) {
    const int fd = testing::connect_loopback(server_->port());
    EXPECT_GE(fd, 0);
    if (fd < 0) return {};
    std::string request = std::string("POST ") + kConfirm + " HTTP/1.1\r\nHost: 127.0.0.1\r\n";
    if (!token.empty()) request += "Authorization: Bearer " + token + "\r\n";
    request += "Content-Type: application/json\r\nContent-Length: " + std::to_string(content_length) + "\r\n\r\n";
    EXPECT_EQ(::send(fd, request.data(), request.size(), 0), static_cast<ssize_t>(request.size()));
    std::string got = testing::read_responses(fd, 1, wait);
    ::close(fd);
    return got;
  }

  bool flagged(TileKey key) {
    auto v = map_.store->validity(map_.map.id, key);
    return v.ok() && v->flagged;
  }
};

TEST_F(RepairConfirmationRouteTest, OnlyAnOperatorConfirmsAndIsRefusedBeforeTheBodyIsRead) {
  const auto started = std::chrono::steady_clock::now();
  const std::string anonymous = headers_only("", 10'000);
  EXPECT_EQ(anonymous.rfind("HTTP/1.1 401", 0), 0u) << anonymous;
  EXPECT_NE(anonymous.find("WWW-Authenticate"), std::string::npos) << anonymous;
  const std::string robot = headers_only(map_.robot, 10'000);
  EXPECT_EQ(robot.rfind("HTTP/1.1 403", 0), 0u) << robot;
  // Answered without waiting for the 10 KB that never came (the read timeout is seconds).
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), 2.0);
  // The same request from an operator is admitted, and its body awaited: no answer yet.
  EXPECT_EQ(headers_only(map_.op, 10'000, std::chrono::milliseconds(300)), "");
  EXPECT_FALSE(map_.store->validity(map_.map.id, {1, 1}).ok()) << "nothing is written";
}

TEST_F(RepairConfirmationRouteTest, AnotherVersionThanTheHeadIsAConflictAndBadBodiesAreClear) {
  auto op = server_->client(map_.op);
  const std::string good = json{{"evidence", {{"head", {{"confirm", true}}}}}}.dump();
  // The comparison was made on v2; the head is v1.
  auto res = op.Post("/api/v1/maps/demo/tiles/1/1/versions/2/confirm", good, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 409) << res->body;
  EXPECT_EQ(error_code(res), "ABORTED");
  EXPECT_EQ(body(res)["current_head"]["version"], 1);

  const auto status_of = [&](const std::string& path, const std::string& payload) {
    auto r = op.Post(path, payload, "application/json");
    return r ? r->status : -1;
  };
  EXPECT_EQ(status_of(kConfirm, ""), 400);
  EXPECT_EQ(status_of(kConfirm, "not json"), 400);
  EXPECT_EQ(status_of(kConfirm, "[1, 2]"), 400);
  EXPECT_EQ(status_of(kConfirm, R"({"evidence": [1]})"), 400);
  EXPECT_EQ(status_of(kConfirm, R"({"note": "no evidence"})"), 400);
  EXPECT_EQ(status_of("/api/v1/maps/demo/tiles/1/1/versions/0/confirm", good), 400);
  EXPECT_EQ(status_of("/api/v1/maps/demo/tiles/9/9/versions/1/confirm", good), 404);  // no such tile
  EXPECT_EQ(status_of("/api/v1/maps/nowhere/tiles/1/1/versions/1/confirm", good), 404);
  // Evidence beyond what is kept: 400; a body beyond the route's bound: 413.
  const std::string padding(65 * 1024, 'x');
  EXPECT_EQ(status_of(kConfirm, json{{"evidence", {{"pad", padding}}}}.dump()), 400);
  EXPECT_EQ(status_of(kConfirm, json{{"evidence", {{"pad", padding + padding}}}}.dump()), 413);
  EXPECT_FALSE(map_.store->validity(map_.map.id, {1, 1}).ok()) << "nothing is written";
}

TEST_F(RepairConfirmationRouteTest, AConfirmationClearsTheFlagAndStartsTheHeadFresh) {
  auto robot = server_->client(map_.robot);
  auto op = server_->client(map_.op);
  const auto post_reports = [&](const std::string& prefix) {
    const json batch = {{"reports", {bad_report(prefix + "1"), bad_report(prefix + "2"), bad_report(prefix + "3")}}};
    auto r = robot.Post("/api/v1/maps/demo/reports", batch.dump(), "application/json");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
  };
  post_reports("a");
  ASSERT_TRUE(flagged({1, 1}));
  // Reports received in the confirmation's millisecond still count: keep them apart.
  std::this_thread::sleep_for(std::chrono::milliseconds(5));

  const json evidence = {{"head", {{"heldout", {{"tile_inlier_fraction", 0.93}}}, {"confirm", true}}},
                         {"rebuild", {{"heldout", {{"tile_inlier_fraction", 0.91}}}}}};
  auto res = op.Post(kConfirm, json{{"evidence", evidence}}.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const json stored = body(res);
  EXPECT_EQ(stored["flagged"], false);
  EXPECT_DOUBLE_EQ(stored["score"].get<double>(), 1.0);
  const json e = json::parse(stored["evidence_json"].get<std::string>());
  EXPECT_EQ(e["source"], "repair");
  EXPECT_EQ(e["outcome"], "confirmed");
  EXPECT_EQ(e["tile_version"], 1);
  EXPECT_EQ(e["author"], "alice");  // the token's name
  EXPECT_EQ(e["evidence"], evidence);
  EXPECT_FALSE(flagged({1, 1}));
  auto listed = op.Get("/api/v1/maps/demo/flagged");
  ASSERT_TRUE(listed);
  EXPECT_TRUE(body(listed)["tiles"].empty()) << listed->body;

  // A fusion after it (a good report from the next pass) does not count the
  // three condemning reports, and carries the confirmation forward.
  const json good = {{"report_uid", "good1"},
                     {"ix", 1},
                     {"iy", 1},
                     {"observed_unix_ms", wall_ms()},
                     {"tile_version", 1},
                     {"points_in_tile", 1000},
                     {"inlier_ratio", 0.9},
                     {"unexplained_ratio", 0.02},
                     {"free_space_violation_ratio", 0.0}};
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  res = robot.Post("/api/v1/maps/demo/reports", good.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_FALSE(flagged({1, 1}));
  auto v = map_.store->validity(map_.map.id, {1, 1});
  ASSERT_TRUE(v.ok());
  const json fused = json::parse(v->evidence_json);
  EXPECT_EQ(fused["repair_confirmation"]["tile_version"], 1) << v->evidence_json;
  EXPECT_EQ(fused["repair_confirmation"]["evidence"], evidence);
  EXPECT_EQ(fused["reports"]["counted"], 1) << v->evidence_json;

  // Reports after it count from scratch: a tile that is broken after all is flagged again.
  post_reports("b");
  EXPECT_TRUE(flagged({1, 1}));
}

}  // namespace
}  // namespace fleetmap::api
