// `fleetmap serve`'s slow-client bounds as flags (issue 17): out-of-range
// values are refused before the server starts, and a header deadline given on
// the command line is the one the running server enforces. Also the
// binary's allocator settings, which keep the server's memory flat.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "api_test_support.hpp"

namespace fleetmap::api {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs `fleetmap serve --db DB ARGS...`, stderr to `log`; returns the child's pid.
pid_t start_serve(const std::string& db, const std::vector<std::string>& args, const std::string& log) {
  std::vector<std::string> argv = {"fleetmap",  "serve", "--db",         db,   "--listen", "127.0.0.1:0",
                                   "--threads", "4",     "--access-log", "off"};
  argv.insert(argv.end(), args.begin(), args.end());
  const pid_t child = ::fork();
  if (child == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 2);
    std::vector<char*> raw;
    for (auto& a : argv) raw.push_back(a.data());
    raw.push_back(nullptr);
    ::execv(kFleetmap.c_str(), raw.data());
    ::_exit(127);
  }
  return child;
}

int wait_exit(pid_t child) {
  int status = 0;
  if (::waitpid(child, &status, 0) != child) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(ServeCli, RefusesConnectionLimitsOutOfRange) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  testing::TempDir dir;
  const std::string db = dir.file("map.db");
  testing::make_test_map(db);
  const std::string log = dir.file("serve.log");
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--header-timeout-s", "0"}, "--header-timeout-s must be in (0, 600]"},
      {{"--header-timeout-s", "nan"}, "--header-timeout-s must be in (0, 600]"},
      {{"--header-timeout-s", "601"}, "--header-timeout-s must be in (0, 600]"},
      {{"--header-timeout-s", "2", "--pressured-header-timeout-s", "3"}, "--pressured-header-timeout-s must be in"},
      {{"--pressured-header-timeout-s", "-1"}, "--pressured-header-timeout-s must be in"},
      {{"--body-timeout-s", "0"}, "--body-timeout-s must be in (0, 86400]"},
      {{"--reserved-workers", "4"}, "--reserved-workers must be below --threads"},
      {{"--keep-alive-timeout-s", "0"}, "--keep-alive-timeout-s"},
      {{"--max-header-kb", "0"}, "--max-header-kb"},
  };
  for (const auto& [args, message] : cases) {
    SCOPED_TRACE(args.front() + " " + args[1]);
    const pid_t child = start_serve(db, args, log);
    ASSERT_GT(child, 0);
    EXPECT_NE(wait_exit(child), 0);
    const std::string text = read_text(log);
    EXPECT_NE(text.find(message), std::string::npos) << text;
    EXPECT_EQ(text.find("listening on"), std::string::npos) << text;
  }
}

// A client that trickles header lines is cut off after --header-timeout-s,
// not after the 10 s default.
TEST(ServeCli, HeaderTimeoutFlagBoundsASlowClient) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  testing::TempDir dir;
  const std::string db = dir.file("map.db");
  testing::make_test_map(db);
  const std::string log = dir.file("serve.log");
  const pid_t child = start_serve(db, {"--header-timeout-s", "0.5", "--pressured-header-timeout-s", "0.5"}, log);
  ASSERT_GT(child, 0);
  int port = 0;
  const std::regex listening("listening on http://127\\.0\\.0\\.1:([0-9]+)");
  for (int i = 0; i < 300 && port == 0; ++i) {
    std::smatch m;
    const std::string text = read_text(log);
    if (std::regex_search(text, m, listening)) port = std::stoi(m[1]);
    if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_NE(port, 0) << read_text(log);

  const int sock = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(sock, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  ASSERT_EQ(::connect(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  timeval tv{0, 100'000};
  ::setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  const std::string request_line = "GET /healthz HTTP/1.1\r\n";
  ASSERT_EQ(::send(sock, request_line.data(), request_line.size(), MSG_NOSIGNAL),
            static_cast<ssize_t>(request_line.size()));
  const auto started = Clock::now();
  bool closed = false;
  while (!closed && Clock::now() - started < std::chrono::seconds(5)) {
    const std::string line = "X-Slow: 1\r\n";
    if (::send(sock, line.data(), line.size(), MSG_NOSIGNAL) < 0) {
      closed = true;
      break;
    }
    char buf[256];
    const ssize_t n = ::recv(sock, buf, sizeof(buf), 0);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) closed = true;
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
  ::close(sock);
  ::kill(child, SIGTERM);
  EXPECT_EQ(wait_exit(child), 0) << read_text(log);
  EXPECT_TRUE(closed) << "the slow client was still connected after " << seconds << " s";
  EXPECT_LT(seconds, 3.0);
}

// The binary's jemalloc settings (tools/allocator_settings.cpp) reach the
// allocator: freed pages are returned by a background thread after 1 s.
TEST(ServeCli, TheAllocatorReturnsFreedPagesOnATimer) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  testing::TempDir dir;
  const std::string out = dir.file("stats.txt");
  // Only the statistics' general section, printed at exit; the other options stay the binary's.
  const std::string command = "MALLOC_CONF=stats_print:true,stats_print_opts:mdablxeh " + kFleetmap.string() +
                              " --version > /dev/null 2> " + out;
  ASSERT_EQ(std::system(command.c_str()), 0);
  const std::string stats = read_text(out);
  EXPECT_NE(stats.find("opt.background_thread: true"), std::string::npos) << stats;
  EXPECT_NE(stats.find("opt.dirty_decay_ms: 1000 "), std::string::npos) << stats;
}

}  // namespace
}  // namespace fleetmap::api
