// The HTTP API end to end: a real server over a real SQLite store, spoken to
// with a plain HTTP client.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <nlohmann/json.hpp>
#include <set>

#include "api/openapi.hpp"
#include "tests/api/api_server_fixture.hpp"

namespace fleetmap::api {
namespace {

using nlohmann::json;
using testing::ApiServerTest;
using testing::RunningServer;
using testing::TempDir;

TEST_F(ApiServerTest, HealthReadinessAndOpenApi) {
  auto c = server_->client();
  auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  auto ready = c.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);
  auto doc = c.Get("/api/v1/openapi.json");
  ASSERT_TRUE(doc);
  ASSERT_EQ(doc->status, 200);
  const json openapi = json::parse(doc->body);
  EXPECT_EQ(openapi["openapi"], "3.0.3");
  // Every registered route is described, and nothing is described that is not routed.
  std::set<std::string> documented;
  for (const auto& [path, item] : openapi["paths"].items()) {
    for (const auto& [method, op] : item.items()) {
      if (op.is_object() && op.contains("operationId")) documented.insert(op["operationId"].get<std::string>());
    }
  }
  std::set<std::string> routed;
  for (const std::string& id : server_->server().operation_ids()) {
    if (id != "root") routed.insert(id);
  }
  EXPECT_EQ(documented, routed);
}

TEST_F(ApiServerTest, ReadsNeedAReaderToken) {
  auto anonymous = server_->client();
  auto res = anonymous.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
  EXPECT_EQ(error_code(res), "UNAUTHENTICATED");
  EXPECT_FALSE(res->get_header_value("WWW-Authenticate").empty());

  auto bogus = server_->client("not-a-real-secret");
  res = bogus.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);

  auto reader = server_->client(map_.reader);
  res = reader.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  const json m = body(res);
  EXPECT_EQ(m["name"], "demo");
  EXPECT_EQ(m["tile_size_m"], 20.0);
  EXPECT_EQ(m["current_revision"], 12);

  res = reader.Get("/api/v1/maps");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(body(res)["maps"].size(), 1u);

  res = reader.Get("/api/v1/auth/whoami");
  ASSERT_TRUE(res);
  EXPECT_EQ(body(res)["name"], "reader-1");
  EXPECT_EQ(body(res)["role"], "reader");
}

TEST_F(ApiServerTest, RevokedTokenIsRefusedAfterTheCacheTtl) {
  ASSERT_TRUE(map_.store->revoke_token("reader-1").ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(2100));  // token_cache_ttl_s = 2
  auto reader = server_->client(map_.reader);
  auto res = reader.Get("/api/v1/maps/demo");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
}

TEST_F(ApiServerTest, UnknownMapRouteAndBadParametersGetJsonErrors) {
  auto c = server_->client(map_.reader);
  auto res = c.Get("/api/v1/maps/nope");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_EQ(error_code(res), "NOT_FOUND");

  res = c.Get("/api/v1/no/such/route");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_EQ(error_code(res), "NOT_FOUND");

  res = c.Get("/api/v1/maps/demo/tiles?x=abc&y=0&radius_m=10");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "INVALID_ARGUMENT");

  res = c.Get("/api/v1/maps/demo/tiles/99/99");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);

  res = c.Get("/api/v1/maps/demo/changes?since=-1");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
}

TEST_F(ApiServerTest, TilesByMapPointRadiusAndBox) {
  auto c = server_->client(map_.reader);
  // Disk of 5 m around (30, 30): tile (1,1) only.
  auto res = c.Get("/api/v1/maps/demo/tiles?x=30&y=30&radius_m=5");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  json j = body(res);
  ASSERT_EQ(j["count"], 1);
  EXPECT_EQ(j["tiles"][0]["ix"], 1);
  EXPECT_EQ(j["tiles"][0]["iy"], 1);
  EXPECT_EQ(j["tiles"][0]["blob_url"], "/api/v1/maps/demo/tiles/1/1/versions/1/blob");

  // Disk of 15 m around (40, 20): touches ix 1..2, iy 0..1 (4 tiles), not the corners beyond.
  res = c.Get("/api/v1/maps/demo/tiles?x=40&y=20&radius_m=15");
  ASSERT_TRUE(res);
  j = body(res);
  std::set<std::pair<int, int>> keys;
  for (const auto& t : j["tiles"]) keys.insert({t["ix"].get<int>(), t["iy"].get<int>()});
  EXPECT_EQ(keys, (std::set<std::pair<int, int>>{{1, 0}, {1, 1}, {2, 0}, {2, 1}}));

  // A box covering x in [0, 45), y in [0, 15]: ix 0..2, iy 0.
  res = c.Get("/api/v1/maps/demo/tiles?min_x=0&min_y=0&max_x=45&max_y=15");
  ASSERT_TRUE(res);
  j = body(res);
  EXPECT_EQ(j["count"], 3);

  // Far away: nothing, not an error.
  res = c.Get("/api/v1/maps/demo/tiles?x=5000&y=5000&radius_m=10");
  ASSERT_TRUE(res);
  EXPECT_EQ(body(res)["count"], 0);
}

TEST_F(ApiServerTest, TilesByWgs84Position) {
  auto c = server_->client(map_.reader);
  // The map origin itself lies at the corner of tiles (0,0), (-1,0)...: only (0,0) exists nearby.
  auto res = c.Get("/api/v1/maps/demo/tiles?lat=31.0251&lon=121.4335&radius_m=3");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const json j = body(res);
  ASSERT_EQ(j["count"], 1);
  EXPECT_EQ(j["tiles"][0]["ix"], 0);
  EXPECT_EQ(j["tiles"][0]["iy"], 0);
  EXPECT_NEAR(j["query"]["x_m"].get<double>(), 0.0, 1e-6);

  res = c.Get("/api/v1/maps/demo/tiles?lat=95&lon=0&radius_m=3");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  res = c.Get("/api/v1/maps/demo/tiles?lat=31.0&radius_m=3");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
}

TEST_F(ApiServerTest, QueryLimitsAreEnforced) {
  auto c = server_->client(map_.reader);
  auto res = c.Get("/api/v1/maps/demo/tiles?x=0&y=0&radius_m=501");  // max_radius_m = 500
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(json::parse(res->body)["error"]["message"].get<std::string>().find("radius"), std::string::npos);
  // 500 m radius = ~50 x 50 cells > 400 tiles per query.
  res = c.Get("/api/v1/maps/demo/tiles?x=0&y=0&radius_m=500");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  res = c.Get("/api/v1/maps/demo/changes?limit=0");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
}

TEST_F(ApiServerTest, BlobHasStrongEtagAndAnswers304) {
  auto c = server_->client(map_.reader);
  auto res = c.Get("/api/v1/maps/demo/tiles/2/1/blob");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/octet-stream");
  const std::string etag = res->get_header_value("ETag");
  EXPECT_EQ(etag, "\"" + sha256_hex(res->body) + "\"");
  EXPECT_EQ(res->get_header_value("Cache-Control"), "public, max-age=5");
  EXPECT_EQ(res->get_header_value("X-Fleetmap-Version"), "1");
  auto decoded = decode_tile(res->body);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->points.size(), 200u);
  EXPECT_EQ(decoded->key, (TileKey{2, 1}));

  res = c.Get("/api/v1/maps/demo/tiles/2/1/blob", {{"If-None-Match", etag}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 304);
  EXPECT_TRUE(res->body.empty());
  EXPECT_EQ(res->get_header_value("ETag"), etag);

  // Lists, weak tags and * per RFC 9110; a different tag gets the body.
  res = c.Get("/api/v1/maps/demo/tiles/2/1/blob", {{"If-None-Match", "\"abc\", W/" + etag}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 304);
  res = c.Get("/api/v1/maps/demo/tiles/2/1/blob", {{"If-None-Match", "*"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 304);
  res = c.Get("/api/v1/maps/demo/tiles/2/1/blob", {{"If-None-Match", "\"0000\""}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);

  // The versioned URL: same bytes, immutable.
  res = c.Get("/api/v1/maps/demo/tiles/2/1/versions/1/blob");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("ETag"), etag);
  EXPECT_EQ(res->get_header_value("Cache-Control"), "public, max-age=31536000, immutable");
  res = c.Get("/api/v1/maps/demo/tiles/2/1/versions/9/blob");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
}

TEST_F(ApiServerTest, BlobAsPcdInMapAndTileFrames) {
  auto c = server_->client(map_.reader);
  auto res = c.Get("/api/v1/maps/demo/tiles/2/1/blob?format=pcd");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/x-pcd");
  const std::string& pcd = res->body;
  const std::size_t data = pcd.find("DATA binary\n");
  ASSERT_NE(data, std::string::npos);
  EXPECT_NE(pcd.find("FIELDS x y z intensity\n"), std::string::npos);
  EXPECT_NE(pcd.find("POINTS 200\n"), std::string::npos);
  const std::size_t payload = data + std::string("DATA binary\n").size();
  ASSERT_EQ(pcd.size() - payload, 200u * 16u);
  // Map frame: every point inside tile (2,1)'s bounds [40,60) x [20,40).
  for (std::size_t i = 0; i < 200; ++i) {
    float xyz[4];
    std::memcpy(xyz, pcd.data() + payload + i * 16, 16);
    EXPECT_GE(xyz[0], 40.0f);
    EXPECT_LT(xyz[0], 60.0f);
    EXPECT_GE(xyz[1], 20.0f);
    EXPECT_LT(xyz[1], 40.0f);
  }
  const std::string etag_pcd = res->get_header_value("ETag");
  res = c.Get("/api/v1/maps/demo/tiles/2/1/blob?format=pcd&frame=tile");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_NE(res->body.find("VIEWPOINT 40 20 0 1 0 0 0\n"), std::string::npos);
  EXPECT_NE(res->get_header_value("ETag"), etag_pcd);  // another representation, another tag
  res = c.Get("/api/v1/maps/demo/tiles/2/1/blob?format=png");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
}

TEST_F(ApiServerTest, JsonIsGzippedWhenAskedAndBlobsAreNot) {
  httplib::Client c("127.0.0.1", server_->port());
  c.set_bearer_token_auth(map_.reader.c_str());
  c.set_decompress(false);
  auto res = c.Get("/api/v1/maps/demo/changes?since=0", {{"Accept-Encoding", "gzip"}});
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Encoding"), "gzip");
  res = c.Get("/api/v1/maps/demo/tiles/0/0/blob", {{"Accept-Encoding", "gzip"}});
  ASSERT_TRUE(res);
  EXPECT_TRUE(res->get_header_value("Content-Encoding").empty());  // zstd inside already
}

// Browsers offer brotli first; the server answers JSON with gzip (brotli at
// cpp-httplib's quality 11 costs seconds on large bodies), and the body
// decompresses to the same JSON that an uncompressed request gets.
TEST_F(ApiServerTest, JsonOfferedBrotliIsAnsweredWithGzipThatDecodesToTheSameBody) {
  httplib::Client raw("127.0.0.1", server_->port());
  raw.set_bearer_token_auth(map_.reader.c_str());
  raw.set_decompress(false);
  auto compressed = raw.Get("/api/v1/maps/demo/changes?since=0", {{"Accept-Encoding", "br, gzip, deflate"}});
  ASSERT_TRUE(compressed);
  ASSERT_EQ(compressed->status, 200);
  EXPECT_EQ(compressed->get_header_value("Content-Encoding"), "gzip");
  EXPECT_EQ(compressed->get_header_value("Vary"), "Accept-Encoding");
  EXPECT_EQ(compressed->get_header_value_count("Content-Type"), 1u);
  auto plain = raw.Get("/api/v1/maps/demo/changes?since=0", {{"Accept-Encoding", "identity"}});
  ASSERT_TRUE(plain);
  EXPECT_TRUE(plain->get_header_value("Content-Encoding").empty());
  httplib::Client decoding("127.0.0.1", server_->port());
  decoding.set_bearer_token_auth(map_.reader.c_str());
  auto decoded = decoding.Get("/api/v1/maps/demo/changes?since=0", {{"Accept-Encoding", "br, gzip"}});
  ASSERT_TRUE(decoded);
  EXPECT_EQ(nlohmann::json::parse(decoded->body), nlohmann::json::parse(plain->body));
}

TEST_F(ApiServerTest, MetricsCountRequestsStatusesAnd304s) {
  auto c = server_->client(map_.reader);
  auto blob = c.Get("/api/v1/maps/demo/tiles/0/0/blob");
  ASSERT_TRUE(blob);
  auto again = c.Get("/api/v1/maps/demo/tiles/0/0/blob", {{"If-None-Match", blob->get_header_value("ETag")}});
  ASSERT_TRUE(again);
  auto anonymous = server_->client();
  ASSERT_TRUE(anonymous.Get("/api/v1/maps/demo"));
  // A request is counted when its response has been written, which the client
  // may see a moment before: poll (bounded) until the last one is in.
  std::string text;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  do {
    auto res = anonymous.Get("/metrics");
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200);
    text = res->body;
    if (text.find("fleetmap_http_request_duration_seconds_count{route=\"getMap\"} 1\n") != std::string::npos &&
        text.find("fleetmap_http_request_duration_seconds_count{route=\"getTileBlob\"} 2\n") != std::string::npos) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  } while (std::chrono::steady_clock::now() < deadline);
  EXPECT_NE(text.find("fleetmap_http_requests_total{route=\"getTileBlob\",status=\"200\"} 1\n"), std::string::npos)
      << text;
  EXPECT_NE(text.find("fleetmap_http_requests_total{route=\"getTileBlob\",status=\"304\"} 1\n"), std::string::npos);
  EXPECT_NE(text.find("fleetmap_http_requests_total{route=\"getMap\",status=\"401\"} 1\n"), std::string::npos);
  EXPECT_NE(text.find("fleetmap_http_not_modified_total 1\n"), std::string::npos);
  EXPECT_NE(text.find("fleetmap_tile_bytes_served_total " + std::to_string(blob->body.size()) + "\n"),
            std::string::npos);
  EXPECT_NE(text.find("fleetmap_http_request_duration_seconds_count{route=\"getTileBlob\"} 2\n"), std::string::npos);
  EXPECT_NE(text.find("# TYPE fleetmap_http_request_duration_seconds histogram"), std::string::npos);
}

class OpenReadsTest : public ApiServerTest {
  ApiServerSettings settings() override {
    ApiServerSettings s = ApiServerTest::settings();
    s.open_read_maps = {"demo"};
    return s;
  }
};

TEST_F(OpenReadsTest, ReadsOfAnOpenMapNeedNoTokenButWritesDo) {
  auto anonymous = server_->client();
  auto res = anonymous.Get("/api/v1/maps/demo/tiles/0/0/blob");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  res = anonymous.Get("/api/v1/maps");  // not per map: still needs a token
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
  res = anonymous.Post("/api/v1/maps/demo/reports", R"({"report_uid": "a", "ix": 0, "iy": 0})", "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
  // A bad token is refused even where reads are open.
  auto bogus = server_->client("wrong");
  res = bogus.Get("/api/v1/maps/demo/tiles/0/0/blob");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
}

// The in-flight request is made deterministic rather than timed: its headers
// and half its body are sent on a raw socket, the test waits until the server
// counts it in flight, calls stop(), checks that new connections are refused,
// and only then sends the rest. The request must still complete with 200.
TEST(ApiServerLifecycle, StopFinishesInFlightRequests) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  RunningServer server(map.store, ApiServerSettings{});
  json batch = {{"reports", json::array()}};
  for (int i = 0; i < 300; ++i) {
    batch["reports"].push_back({{"report_uid", "u" + std::to_string(i)}, {"ix", i % 4}, {"iy", i % 3}});
  }
  const std::string body = batch.dump();
  const std::string head =
      "POST /api/v1/maps/demo/reports HTTP/1.1\r\nHost: 127.0.0.1\r\n"
      "Authorization: Bearer " +
      map.robot +
      "\r\nContent-Type: application/json\r\n"
      "Content-Length: " +
      std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n";
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(server.port()));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  const auto send_all = [fd](const std::string& data) {
    for (std::size_t done = 0; done < data.size();) {
      const ssize_t n = ::send(fd, data.data() + done, data.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return false;
      done += static_cast<std::size_t>(n);
    }
    return true;
  };
  // The in-flight gauge, as /metrics reports it (it counts that /metrics request too).
  auto probe = server.client();
  const auto wait_for_in_flight = [&probe](int expected) {
    for (const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
         std::chrono::steady_clock::now() < deadline;) {
      auto res = probe.Get("/metrics");
      if (res &&
          res->body.find("fleetmap_http_in_flight_requests " + std::to_string(expected) + "\n") != std::string::npos) {
        return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return false;
  };
  ASSERT_TRUE(wait_for_in_flight(1)) << "requests from the start-up probe still counted";
  ASSERT_TRUE(send_all(head + body.substr(0, body.size() / 2)));
  // In flight: routed, its body not complete.
  ASSERT_TRUE(wait_for_in_flight(2)) << "the half-sent request never reached the router";

  server.server().stop();  // returns at once; run() returns once the request is done
  auto refused = server.client();
  refused.set_connection_timeout(std::chrono::milliseconds(500));
  EXPECT_FALSE(refused.Get("/healthz")) << "the listener is still open after stop()";

  ASSERT_TRUE(send_all(body.substr(body.size() / 2)));
  std::string response;
  char buf[4096];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof(buf), 0)) > 0;) response.append(buf, static_cast<std::size_t>(n));
  ::close(fd);
  EXPECT_EQ(response.rfind("HTTP/1.1 200", 0), 0u) << response.substr(0, 200);
  server.stop();  // joins run()
  EXPECT_TRUE(server.run_status().ok()) << server.run_status();
  auto after = map.store->list_reports(map.map.id, 0, std::nullopt, 2000);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->size(), 300u);
  // Stopped: nothing listens any more.
  auto c = server.client();
  EXPECT_FALSE(c.Get("/healthz"));
}

}  // namespace
}  // namespace fleetmap::api
