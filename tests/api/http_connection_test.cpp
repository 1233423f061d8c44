// The server's connection loop (api/internal/bounded_http_server.hpp): bytes
// a client sends ahead belong to its next request, gathered writes reach the
// client whole, and idle keep-alive connections do not hold up stop().
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>

#include "tests/api/api_test_support.hpp"
#include "tests/api/raw_http.hpp"

namespace fleetmap::api {
namespace {

using testing::make_blob;
using testing::make_test_map;
using testing::RunningServer;
using testing::TempDir;
using Clock = std::chrono::steady_clock;
using testing::connect_loopback;
using testing::count_of;
using testing::read_responses;

TEST(HttpConnection, RequestsSentAheadOnOneConnectionAreAllAnswered) {
  TempDir dir;
  auto t = make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.threads = 4;
  RunningServer server(t.store, settings);
  const int fd = connect_loopback(server.port());
  ASSERT_GE(fd, 0);
  // Three requests in one send: the server's first read takes in all three.
  const std::string one = "GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n";
  const std::string three = one + one + one;
  ASSERT_EQ(::send(fd, three.data(), three.size(), MSG_NOSIGNAL), static_cast<ssize_t>(three.size()));
  const std::string got = read_responses(fd, 3, std::chrono::milliseconds(3000));
  ::close(fd);
  EXPECT_EQ(count_of(got, "HTTP/1.1 200 OK"), 3u) << got;
}

TEST(HttpConnection, ABlobLargerThanTheWriteBufferArrivesWholeBetweenSmallAnswers) {
  TempDir dir;
  auto t = make_test_map(dir.file("map.db"));
  CommitRequest c;
  c.key = {9, 9};
  c.blob = make_blob(c.key, 60000, 3);
  c.point_count = 60000;
  c.author = "survey";
  ASSERT_TRUE(t.store->commit(t.map.id, c).ok());
  ASSERT_GT(c.blob.size(), std::size_t{64} << 10) << "the blob must not fit the server's write buffer";
  ApiServerSettings settings;
  settings.threads = 4;
  settings.open_reads = true;
  RunningServer server(t.store, settings);
  httplib::Client client("127.0.0.1", server.port());
  client.set_keep_alive(true);
  for (int round = 0; round < 3; ++round) {
    auto health = client.Get("/healthz");
    ASSERT_TRUE(health);
    EXPECT_EQ(health->status, 200);
    auto blob = client.Get("/api/v1/maps/demo/tiles/9/9/blob");
    ASSERT_TRUE(blob);
    EXPECT_EQ(blob->status, 200);
    EXPECT_EQ(blob->body.size(), c.blob.size());
    EXPECT_TRUE(blob->body == c.blob) << "round " << round << ": the blob's bytes differ";
  }
}

TEST(HttpConnection, IdleKeepAliveConnectionsDoNotHoldUpStop) {
  TempDir dir;
  auto t = make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.threads = 4;
  auto server = std::make_unique<RunningServer>(t.store, settings);
  // Two connections left idle after a request, inside their keep-alive timeout.
  int fds[2];
  for (int& fd : fds) {
    fd = connect_loopback(server->port());
    ASSERT_GE(fd, 0);
    const std::string req = "GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n";
    ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
    ASSERT_EQ(count_of(read_responses(fd, 1, std::chrono::milliseconds(2000)), "HTTP/1.1 200"), 1u);
  }
  const auto start = Clock::now();
  server.reset();
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - start).count(), 0.6) << "stop() waited for idle connections";
  for (const int fd : fds) ::close(fd);
}

}  // namespace
}  // namespace fleetmap::api
