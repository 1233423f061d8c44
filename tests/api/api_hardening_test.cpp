// What a hostile client, or a broken robot, sends the server (issue 17):
// deep and huge JSON, unauthenticated, chunked and gzip-bombed bodies, slow
// clients holding workers, clocks far ahead, points outside their tile. Each
// case must end in a clear 4xx with the server's memory and workers bounded.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "api/http_transport.hpp"
#include "tests/api/api_test_support.hpp"

namespace fleetmap::api {
namespace {

using testing::make_test_map;
using testing::RunningServer;
using testing::TempDir;
using testing::TestMap;
using Clock = std::chrono::steady_clock;

const char* const kReports = "/api/v1/maps/demo/reports";

// This process's resident set, current and peak since reset_peak_rss(), in bytes.
std::size_t status_kb(const char* field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field, 0) == 0) return std::stoul(line.substr(std::strlen(field)));
  }
  return 0;
}
std::size_t rss_bytes() { return status_kb("VmRSS:") * 1024; }
std::size_t peak_rss_bytes() { return status_kb("VmHWM:") * 1024; }
// Linux: writing 5 to clear_refs resets VmHWM to the current RSS.
bool reset_peak_rss() { return static_cast<bool>(std::ofstream("/proc/self/clear_refs") << "5"); }

// `decoded_bytes` of `fill` gzipped, built in 1 MB pieces (never whole in memory).
std::string gzip_of(char fill, std::size_t decoded_bytes) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 9, Z_DEFLATED, 15 + 16, 9, Z_DEFAULT_STRATEGY), Z_OK);
  const std::string piece(1u << 20, fill);
  std::string out;
  std::vector<unsigned char> buffer(1u << 16);
  std::size_t left = decoded_bytes;
  int rc = Z_OK;
  do {
    const std::size_t n = std::min(left, piece.size());
    left -= n;
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(piece.data()));
    zs.avail_in = static_cast<uInt>(n);
    do {
      zs.next_out = buffer.data();
      zs.avail_out = static_cast<uInt>(buffer.size());
      rc = deflate(&zs, left == 0 ? Z_FINISH : Z_NO_FLUSH);
      out.append(reinterpret_cast<char*>(buffer.data()), buffer.size() - zs.avail_out);
    } while (zs.avail_out == 0);
  } while (left > 0);
  EXPECT_EQ(rc, Z_STREAM_END);
  deflateEnd(&zs);
  return out;
}

std::string error_message(const httplib::Result& res) {
  if (!res) return "no response";
  const auto j = nlohmann::json::parse(res->body, nullptr, false);
  if (!j.is_object() || !j.contains("error")) return res->body;
  return j["error"].value("message", "");
}

nlohmann::json report_json(const std::string& uid, std::int64_t observed_ms) {
  return {{"report_uid", uid},
          {"ix", 1},
          {"iy", 1},
          {"observed_unix_ms", observed_ms},
          {"tile_version", 1},
          {"points_in_tile", 500},
          {"inlier_ratio", 0.9},
          {"unexplained_ratio", 0.02},
          {"free_space_violation_ratio", 0.0}};
}

std::int64_t wall_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

class ApiHardeningTest : public ::testing::Test {
 protected:
  void SetUp() override { t_ = make_test_map(dir_.file("map.db")); }

  ApiServerSettings settings() const {
    ApiServerSettings s;
    s.threads = 8;
    return s;
  }

  void expect_healthy(RunningServer& server) {
    auto health = server.client().Get("/healthz");
    ASSERT_TRUE(health) << "the server stopped answering";
    EXPECT_EQ(health->status, 200);
  }

  TempDir dir_;
  TestMap t_;
};

TEST_F(ApiHardeningTest, DeepNestingIsRefusedBeforeAnyRecursion) {
  RunningServer server(t_.store, settings());
  // 600 KB of objects nested 100,000 deep: main's server copied such a body
  // (a single report) recursively and died of a stack overflow.
  std::string body;
  for (int i = 0; i < 100'000; ++i) body += "{\"a\":";
  body += "1" + std::string(100'000, '}');
  auto res = server.client(t_.robot).Post(kReports, body, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(error_message(res).find("nests deeper than 64"), std::string::npos) << error_message(res);
  // Arrays, under "reports".
  const std::string arrays = "{\"reports\": " + std::string(300'000, '[') + std::string(300'000, ']') + "}";
  res = server.client(t_.robot).Post(kReports, arrays, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  expect_healthy(server);
}

TEST_F(ApiHardeningTest, HugeDocumentsAreRefusedBeforeTheirDomIsBuilt) {
  RunningServer server(t_.store, settings());
  std::string zeros = "[0";
  for (int i = 0; i < 300'000; ++i) zeros += ",0";
  zeros += "]";
  auto res = server.client(t_.robot).Post(kReports, zeros, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(error_message(res).find("more than 200000 values"), std::string::npos) << error_message(res);

  // A number beyond a double: a 400 that says so, not the parser's 500.
  res = server.client(t_.robot).Post(kReports, R"({"report_uid": "n", "ix": 1, "iy": 1, "inlier_ratio": 1e400})",
                                     "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_message(res), "JSON number '1e400' is out of range (beyond a double)");
}

TEST_F(ApiHardeningTest, UnauthenticatedBodiesGet401WithoutBeingRead) {
  RunningServer server(t_.store, settings());
  const std::string bomb = gzip_of(' ', 150u << 20);  // ~150 KB that inflates to 150 MB
  httplib::Headers gzip{{"Content-Encoding", "gzip"}};
  ASSERT_TRUE(reset_peak_rss());
  const std::size_t before = rss_bytes();
  auto res = server.client().Post(kReports, gzip, bomb, "application/json");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 401);
  EXPECT_LT(peak_rss_bytes(), before + (20u << 20)) << "the server inflated a body nobody authenticated";
  // A wrong token, and a reader's token on a robot route, fare the same.
  res = server.client("not-a-token").Post(kReports, gzip, bomb, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
  res = server.client(t_.reader).Post(kReports, gzip, bomb, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  EXPECT_LT(peak_rss_bytes(), before + (20u << 20));
  expect_healthy(server);
}

TEST_F(ApiHardeningTest, BodiesAreBoundedAfterDecodingWhateverTheirFraming) {
  ApiServerSettings s = settings();
  s.max_json_body_bytes = 1u << 20;
  RunningServer server(t_.store, s);
  ASSERT_TRUE(reset_peak_rss());
  const std::size_t before = rss_bytes();

  // An authenticated gzip bomb: 64 MB of '[' in 64 KB.
  const std::string bomb = gzip_of('[', 64u << 20);
  auto res = server.client(t_.robot).Post(kReports, {{"Content-Encoding", "gzip"}}, bomb, "application/json");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 413);
  EXPECT_NE(error_message(res).find("after decoding"), std::string::npos) << error_message(res);

  // Chunked, with no Content-Length to check up front.
  std::size_t sent = 0;
  const std::string piece(64u << 10, ' ');
  res = server.client(t_.robot).Post(
      kReports, {},
      [&](std::size_t, httplib::DataSink& sink) {
        if (sent >= (3u << 20)) {
          sink.done();
          return true;
        }
        sent += piece.size();
        return sink.write(piece.data(), piece.size());
      },
      "application/json");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 413);

  // A declared Content-Length beyond the limit is refused before reading.
  res = server.client(t_.robot).Post(kReports, std::string((1u << 20) + 1, ' '), "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413);
  EXPECT_LT(peak_rss_bytes(), before + (24u << 20));

  // A body-carrying request no route matches is not read either.
  res = server.client(t_.robot).Post("/api/v1/no/such/route", {{"Content-Encoding", "gzip"}}, bomb, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_LT(peak_rss_bytes(), before + (24u << 20));
  expect_healthy(server);
}

TEST_F(ApiHardeningTest, ReportsFromAClockFarAheadAreRefused) {
  RunningServer server(t_.store, settings());
  const nlohmann::json year_ahead = {{"reports", {report_json("ahead", wall_ms() + 365 * 86'400'000LL)}}};
  auto res = server.client(t_.robot).Post(kReports, year_ahead.dump(), "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(error_message(res).find("ahead of the server's clock"), std::string::npos) << error_message(res);
  // A minute ahead is within the tolerance.
  const nlohmann::json minute_ahead = {{"reports", {report_json("minute", wall_ms() + 60'000)}}};
  res = server.client(t_.robot).Post(kReports, minute_ahead.dump(), "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200) << res->body;
}

TEST_F(ApiHardeningTest, AUidRepeatedInOneBatchIsStoredOnce) {
  RunningServer server(t_.store, settings());
  const nlohmann::json batch = {{"reports", {report_json("twice", wall_ms()), report_json("twice", wall_ms())}}};
  auto res = server.client(t_.robot).Post(kReports, batch.dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const auto j = nlohmann::json::parse(res->body);
  EXPECT_EQ(j["stored"], 1);
  EXPECT_EQ(j["duplicates"], 1);
}

TEST_F(ApiHardeningTest, CommitsOfPointsOutsideTheirTileAreRefused) {
  RunningServer server(t_.store, settings());
  TileCloud cloud = testing::make_cloud({1, 1}, 100, 3);
  cloud.points.push_back({500.0f, 5.0f, 1.0f, 0.0f});  // 480 m east of the tile's far edge
  const std::string blob = encode_tile(cloud).value();
  auto res = server.client(t_.op).Post("/api/v1/maps/demo/tiles/1/1/versions?based_on_version=1", blob,
                                       "application/octet-stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(error_message(res).find("outside the tile"), std::string::npos) << error_message(res);
}

// A loopback socket that sends a request's headers a line at a time, never finishing.
class SlowClient {
 public:
  explicit SlowClient(int port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<std::uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
    if (connected_) send_text("GET /healthz HTTP/1.1\r\nHost: x\r\n");
  }
  ~SlowClient() { ::close(fd_); }
  SlowClient(const SlowClient&) = delete;
  SlowClient& operator=(const SlowClient&) = delete;

  // False once the server has closed the connection (or answered it).
  bool trickle() {
    if (!connected_ || closed()) return false;
    return send_text("X-Slow: " + std::to_string(lines_++) + "\r\n");
  }
  bool closed() const {
    pollfd pfd{fd_, POLLIN, 0};
    return ::poll(&pfd, 1, 0) > 0;  // readable: an answer or EOF; either way the server is done with it
  }

 private:
  bool send_text(const std::string& s) { return ::send(fd_, s.data(), s.size(), MSG_NOSIGNAL) == ssize_t(s.size()); }
  int fd_;
  bool connected_ = false;
  int lines_ = 0;
};

TEST_F(ApiHardeningTest, AWholeRequestHasOneDeadlineNotOnePerRead) {
  ApiServerSettings s = settings();
  s.header_timeout_s = 0.8;
  RunningServer server(t_.store, s);
  SlowClient slow(server.port());
  const auto start = Clock::now();
  // One header line every 100 ms: each read is quick, the request never ends.
  while (slow.trickle() && Clock::now() - start < std::chrono::seconds(5)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const double held_s = std::chrono::duration<double>(Clock::now() - start).count();
  EXPECT_TRUE(slow.closed());
  EXPECT_LT(held_s, 2.5) << "a trickled request held its worker past its deadline";
  EXPECT_GT(held_s, 0.5);
}

TEST_F(ApiHardeningTest, SlowClientsDoNotLockOutOthers) {
  ApiServerSettings s = settings();  // 8 workers, 1 reserved
  s.header_timeout_s = 20.0;         // longer than the test: only pressure can end the slow requests
  s.pressured_header_timeout_s = 0.3;
  RunningServer server(t_.store, s);
  // Twice as many slow clients as workers, each reconnecting when dropped.
  std::atomic<bool> stop{false};
  std::atomic<int> reconnects{0};
  std::vector<std::thread> crowd;
  for (int i = 0; i < 16; ++i) {
    crowd.emplace_back([&, port = server.port()] {
      while (!stop) {
        SlowClient slow(port);
        while (!stop && slow.trickle()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
        ++reconnects;
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the crowd holds every worker
  for (int i = 0; i < 4; ++i) {
    httplib::Client c("127.0.0.1", server.port());
    c.set_connection_timeout(std::chrono::seconds(2));
    c.set_read_timeout(std::chrono::seconds(2));
    const auto start = Clock::now();
    auto res = c.Get("/healthz");
    EXPECT_TRUE(res) << "try " << i << ": /healthz got no answer while slow clients held the workers";
    if (res) {
      EXPECT_EQ(res->status, 200);
    }
    EXPECT_LT(std::chrono::duration<double>(Clock::now() - start).count(), 2.0);
  }
  stop = true;
  for (auto& th : crowd) th.join();
  EXPECT_GT(reconnects.load(), 16) << "the slow clients were never cut off";
}

// A hostile or broken server's huge answer: the robot stops reading at its limit.
TEST(HttpTransportLimits, AResponseBeyondTheLimitIsRefused) {
  httplib::Server hostile;
  const std::string big(3u << 20, 'x');
  hostile.Get("/big", [&](const httplib::Request&, httplib::Response& res) { res.set_content(big, "text/plain"); });
  hostile.set_keep_alive_max_count(1);  // no idle connection to wait out at stop()
  const int port = hostile.bind_to_any_port("127.0.0.1");
  std::thread th([&] { hostile.listen_after_bind(); });
  HttpTransportSettings s;
  s.server_url = "http://127.0.0.1:" + std::to_string(port);
  s.max_response_bytes = 1u << 20;
  auto transport = HttpTransport::create(s);
  ASSERT_TRUE(transport.ok());
  auto res = (*transport)->get("/big");
  EXPECT_EQ(res.status().code(), StatusCode::kResourceExhausted) << res.status();
  s.max_response_bytes = 4u << 20;
  auto roomy = HttpTransport::create(s);
  auto ok = (*roomy)->get("/big");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->body.size(), big.size());
  hostile.stop();
  th.join();
}

}  // namespace
}  // namespace fleetmap::api
