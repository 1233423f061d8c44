// The report outbox: durable before acknowledging, delivered exactly once
// across a server outage and a robot restart.
#include <nlohmann/json.hpp>

#include "api/report_uploader.hpp"
#include "api_test_support.hpp"

namespace fleetmap::api {
namespace {

using testing::RunningServer;
using testing::TempDir;

MismatchReport report_for(TileKey key, double inlier_ratio) {
  MismatchReport r;
  r.key = key;
  r.robot_id = "robot-7";
  r.inlier_ratio = inlier_ratio;
  r.observed_unix_ms = 1700000000000;
  r.tile_version = 1;
  return r;
}

class ReportUploaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = testing::make_test_map(dir_.file("map.db"));
    ApiServerSettings s;
    s.threads = 4;
    server_ = std::make_unique<RunningServer>(map_.store, s);
    port_ = server_->port();
  }
  ReportUploaderSettings settings() const {
    ReportUploaderSettings s;
    s.server_url = "http://127.0.0.1:" + std::to_string(port_);
    s.map_name = "demo";
    s.token = map_.robot;
    s.queue_path = dir_.file("outbox.db");
    s.batch_size = 4;
    s.flush_interval_s = 0.05;
    s.connect_timeout_s = 0.3;
    s.backoff_initial_s = 0.05;
    s.backoff_max_s = 0.2;
    return s;
  }
  std::vector<MismatchReport> stored_reports() {
    auto list = map_.store->list_reports(map_.map.id, 0, std::nullopt, 10000);
    EXPECT_TRUE(list.ok());
    return list.ok() ? *list : std::vector<MismatchReport>{};
  }

  TempDir dir_;
  testing::TestMap map_;
  std::unique_ptr<RunningServer> server_;
  int port_ = 0;
};

TEST_F(ReportUploaderTest, FlushDeliversInBatchesAndEmptiesTheQueue) {
  auto uploader = ReportUploader::open(settings());
  ASSERT_TRUE(uploader.ok()) << uploader.status();
  std::set<std::string> uids;
  for (int i = 0; i < 10; ++i) {
    auto uid = (*uploader)->enqueue(report_for({i % 4, i % 3}, 0.5));
    ASSERT_TRUE(uid.ok()) << uid.status();
    EXPECT_EQ(uid->size(), 32u);  // random 128-bit hex
    uids.insert(*uid);
  }
  EXPECT_EQ(uids.size(), 10u);
  EXPECT_EQ(*(*uploader)->pending(), 10u);
  auto sent = (*uploader)->flush();
  ASSERT_TRUE(sent.ok()) << sent.status();
  EXPECT_EQ(*sent, 10u);  // 3 batches of at most 4
  EXPECT_EQ(*(*uploader)->pending(), 0u);
  const auto stored = stored_reports();
  ASSERT_EQ(stored.size(), 10u);
  for (const auto& r : stored) {
    EXPECT_EQ(uids.count(r.report_uid), 1u);
    EXPECT_EQ(r.author, "robot-7");
  }
}

TEST_F(ReportUploaderTest, InvalidReportIsRefusedAtEnqueue) {
  auto uploader = ReportUploader::open(settings());
  ASSERT_TRUE(uploader.ok());
  auto bad = (*uploader)->enqueue(report_for({0, 0}, 2.0));
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(*(*uploader)->pending(), 0u);
}

TEST_F(ReportUploaderTest, SurvivesOutageAndRestartAndDeliversExactlyOnce) {
  {
    auto uploader = ReportUploader::open(settings());
    ASSERT_TRUE(uploader.ok());
    for (int i = 0; i < 3; ++i) ASSERT_TRUE((*uploader)->enqueue(report_for({0, 0}, 0.9)).ok());
    ASSERT_TRUE((*uploader)->flush().ok());
  }
  server_->stop();
  {
    auto uploader = ReportUploader::open(settings());
    ASSERT_TRUE(uploader.ok());
    (*uploader)->start();
    for (int i = 0; i < 9; ++i) ASSERT_TRUE((*uploader)->enqueue(report_for({1, 1}, 0.2)).ok());
    auto sent = (*uploader)->flush();
    EXPECT_EQ(sent.status().code(), StatusCode::kUnavailable);
    EXPECT_EQ(*(*uploader)->pending(), 9u);
    // The robot shuts down with the server still away.
  }
  EXPECT_EQ(stored_reports().size(), 3u);

  // Server back on the same port, robot restarted: the background loop delivers.
  ApiServerSettings s;
  s.port = port_;
  s.threads = 4;
  RunningServer restarted(map_.store, s);
  auto uploader = ReportUploader::open(settings());
  ASSERT_TRUE(uploader.ok());
  EXPECT_EQ(*(*uploader)->pending(), 9u);
  (*uploader)->start();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (*(*uploader)->pending() > 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(*(*uploader)->pending(), 0u);
  const auto stored = stored_reports();
  EXPECT_EQ(stored.size(), 12u);
  std::set<std::string> uids;
  for (const auto& r : stored) uids.insert(r.report_uid);
  EXPECT_EQ(uids.size(), 12u);  // no report twice
}

TEST_F(ReportUploaderTest, ALostAcknowledgementDoesNotDuplicate) {
  auto uploader = ReportUploader::open(settings());
  ASSERT_TRUE(uploader.ok());
  MismatchReport r = report_for({2, 2}, 0.3);
  r.report_uid = "fixed-uid-1";
  ASSERT_TRUE((*uploader)->enqueue(r).ok());
  ASSERT_TRUE((*uploader)->enqueue(r).ok());  // the same uid twice is queued once
  EXPECT_EQ(*(*uploader)->pending(), 1u);
  // The server already has it (the answer to an earlier send was lost).
  auto c = server_->client(map_.robot);
  auto res = c.Post("/api/v1/maps/demo/reports", R"({"report_uid": "fixed-uid-1", "ix": 2, "iy": 2})",
                    "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  auto sent = (*uploader)->flush();
  ASSERT_TRUE(sent.ok()) << sent.status();
  EXPECT_EQ(*(*uploader)->pending(), 0u);
  EXPECT_EQ(stored_reports().size(), 1u);
}

TEST_F(ReportUploaderTest, WrongRoleKeepsReportsQueued) {
  ReportUploaderSettings s = settings();
  s.token = map_.reader;  // readers may not post reports
  auto uploader = ReportUploader::open(s);
  ASSERT_TRUE(uploader.ok());
  ASSERT_TRUE((*uploader)->enqueue(report_for({0, 0}, 0.5)).ok());
  auto sent = (*uploader)->flush();
  EXPECT_EQ(sent.status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(*(*uploader)->pending(), 1u);
}

}  // namespace
}  // namespace fleetmap::api
